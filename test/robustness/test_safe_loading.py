"""Issue 9: configuration and model files are data, never code.

* An AST scan of every Python file under src/ finds no unsafe deserialisation or code execution: no
  ``yaml.load`` / ``unsafe_load`` / ``full_load`` (nor their ``_all`` forms; ``yaml.load(..., Loader=yaml.SafeLoader)``
  is safe_load and allowed), no ``yaml.Loader`` /
  ``UnsafeLoader`` / ``FullLoader`` / ``CLoader`` / ``Unsafe...``, no pickle-like modules (pickle, cPickle, dill,
  shelve, marshal, joblib), no ``eval`` / ``exec`` / ``compile`` / ``__import__`` builtins, no
  ``numpy.load(..., allow_pickle=True)``. The AST (not grep) is used so comments and strings do not count; the
  scanner itself is tested on planted snippets, so the scan can fail.
* A YAML document with a python tag (``!!python/object/apply:os.system``) is refused by every YAML loader of the
  project with a clear ConfigError, and the command in it never runs.
"""
from __future__ import annotations

import ast
import json
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[2] / 'src'

YAML_FORBIDDEN_CALLS = {'load', 'unsafe_load', 'full_load', 'load_all', 'unsafe_load_all', 'full_load_all'}
YAML_FORBIDDEN_ATTRS = {'Loader', 'UnsafeLoader', 'FullLoader', 'CLoader', 'CFullLoader', 'CUnsafeLoader',
                        'UnsafeConstructor', 'FullConstructor', 'Constructor'}
SAFE_LOADERS = {'SafeLoader', 'CSafeLoader'}
FORBIDDEN_MODULES = {'pickle', 'cPickle', '_pickle', 'dill', 'shelve', 'marshal', 'joblib', 'cloudpickle'}
FORBIDDEN_BUILTINS = {'eval', 'exec', 'compile', '__import__'}


def _dotted(node) -> str:
    parts = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    if isinstance(node, ast.Name):
        parts.append(node.id)
        return '.'.join(reversed(parts))
    return ''


def forbidden(source: str, name: str = '<source>') -> list[str]:
    """Every forbidden construct in ``source`` as 'name:line: what'."""
    tree = ast.parse(source, filename=name)
    yaml_names = {'yaml'}              # names bound to the yaml module (import yaml as y)
    numpy_names = {'numpy', 'np'}
    found = []

    def hit(node, what):
        found.append(f'{name}:{node.lineno}: {what}')

    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split('.')[0] in FORBIDDEN_MODULES:
                    hit(node, f'import {a.name}')
                if a.name == 'yaml':
                    yaml_names.add(a.asname or 'yaml')
                if a.name == 'numpy':
                    numpy_names.add(a.asname or 'numpy')
        elif isinstance(node, ast.ImportFrom):
            mod = (node.module or '').split('.')[0]
            if mod in FORBIDDEN_MODULES:
                hit(node, f'from {node.module} import ...')
            if mod == 'yaml':
                for a in node.names:
                    if a.name in YAML_FORBIDDEN_CALLS | YAML_FORBIDDEN_ATTRS:
                        hit(node, f'from yaml import {a.name}')
    safe = set()                       # yaml.load(..., Loader=yaml.SafeLoader): equivalent to safe_load
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) \
                and _dotted(node.func.value) in yaml_names and node.func.attr in ('load', 'load_all'):
            loader = node.args[1] if len(node.args) > 1 else next(
                (kw.value for kw in node.keywords if kw.arg == 'Loader'), None)
            if loader is not None and _dotted(loader).rsplit('.', 1)[-1] in SAFE_LOADERS \
                    and _dotted(loader).rsplit('.', 1)[0] in yaml_names:
                safe.add(id(node.func))
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and id(node) not in safe:
            base = _dotted(node.value)
            if base in yaml_names and node.attr in YAML_FORBIDDEN_CALLS | YAML_FORBIDDEN_ATTRS:
                hit(node, f'{base}.{node.attr}')
        elif isinstance(node, ast.Call):
            f = node.func
            if isinstance(f, ast.Name) and f.id in FORBIDDEN_BUILTINS:
                hit(node, f'{f.id}(...)')
            dotted = _dotted(f)
            if dotted.rsplit('.', 1)[0] in numpy_names and dotted.endswith('.load'):
                for kw in node.keywords:
                    if kw.arg == 'allow_pickle' and not (isinstance(kw.value, ast.Constant) and not kw.value.value):
                        hit(node, f'{dotted}(allow_pickle=...)')
    return found


def _sources():
    files = sorted(p for p in SRC.rglob('*.py')
                   if not any(part in ('build', 'install', '.eggs') or part.endswith('.egg-info')
                              for part in p.relative_to(SRC).parts))
    assert len(files) > 50, files           # the scan does see the project's sources
    return files


def test_sources_use_safe_loading_only():
    problems = []
    for p in _sources():
        problems += forbidden(p.read_text(encoding='utf-8'), str(p.relative_to(SRC)))
    assert not problems, '\n'.join(problems)


def test_the_sources_do_read_yaml_with_safe_load():
    """Positive control: the loaders exist and call yaml.safe_load (the scan above is not vacuous)."""
    calls = []
    for p in _sources():
        for node in ast.walk(ast.parse(p.read_text(encoding='utf-8'))):
            if isinstance(node, ast.Call) and _dotted(node.func) == 'yaml.safe_load':
                calls.append(p.name)
    assert 'config.py' in calls and 'bag_reader.py' in calls, calls


@pytest.mark.parametrize('snippet, what', [
    ('import yaml\nyaml.load(open("f"))\n', 'yaml.load'),
    ('import yaml\nyaml.load(t, Loader=yaml.FullLoader)\n', 'yaml.load'),
    ('import yaml\nyaml.load(t, yaml.Loader)\n', 'yaml.Loader'),
    ('import yaml as y\nd = y.unsafe_load(t)\n', 'y.unsafe_load'),
    ('import yaml\nd = yaml.full_load(t)\n', 'yaml.full_load'),
    ('import yaml\nL = yaml.Loader\n', 'yaml.Loader'),
    ('import yaml\nyaml.load_all(t, yaml.UnsafeLoader)\n', 'yaml.UnsafeLoader'),
    ('from yaml import load\n', 'from yaml import load'),
    ('import pickle\n', 'import pickle'),
    ('from pickle import loads\n', 'from pickle import'),
    ('import dill as d\n', 'import dill'),
    ('x = eval("1 + 1")\n', 'eval(...)'),
    ('exec("print(1)")\n', 'exec(...)'),
    ('m = __import__("os")\n', '__import__(...)'),
    ('import numpy as np\na = np.load("f.npy", allow_pickle=True)\n', 'np.load(allow_pickle=...)'),
])
def test_scanner_finds_planted_forbidden_calls(snippet, what):
    found = forbidden(snippet)
    assert any(what in f for f in found), found


def test_scanner_ignores_comments_strings_and_safe_calls():
    src = ('import yaml\nimport numpy as np\n'
           '# yaml.load(x) and eval(y) in a comment\n'
           'doc = "yaml.unsafe_load(t); pickle.loads(b); exec(c)"\n'
           'data = yaml.safe_load(text)\n'
           'same = yaml.load(text, Loader=yaml.SafeLoader)\n'
           'fast = yaml.load_all(text, yaml.CSafeLoader)\n'
           'yaml.safe_dump(data)\n'
           'err = yaml.YAMLError\n'
           'a = np.load("f.npy")\n'
           'b = np.load("f.npy", allow_pickle=False)\n'
           'obj.eval()\n')
    assert forbidden(src) == []


# ------------------------------------------------------------------------------------------------ python tags
def _tagged(tmp: Path, head: str) -> str:
    return head + f'!!python/object/apply:os.system ["touch {tmp / "PWNED"}"]\n'


def _vehicle(p):
    from hev_powertrain.config import load_vehicle
    return load_vehicle(p)


def _yaml(p):
    from hev_powertrain.config import load_yaml
    return load_yaml(p)


def _drivers(p):
    from hev_plant_sim.drivers import load_drivers_config
    return load_drivers_config(p)


def _sweep(p):
    from hev_experiments.sweep import load_sweep_config
    return load_sweep_config(p)


def _evaluation(p):
    from hev_experiments.metrics import EvaluationConstants
    return EvaluationConstants.load(p)


def _ecms(p):
    from hev_ecms_controller.config import load_params
    return load_params(p)


@pytest.mark.parametrize('loader, head', [
    (_vehicle, 'schema_version: 1\nname: '),
    (_yaml, 'a: '),
    (_drivers, 'styles: '),
    (_sweep, 'sweep:\n  cycle: '),
    (_evaluation, 'evaluation:\n  soc_ref: '),
    (_ecms, '/**:\n  ros__parameters:\n    strategy: '),
    (_vehicle, ''),                      # the tag as the whole document
], ids=['vehicle', 'load_yaml', 'drivers', 'sweep', 'evaluation', 'ecms_params', 'vehicle-top-level'])
def test_python_tag_is_refused_with_a_clear_message(tmp_path, loader, head):
    from hev_powertrain.errors import ConfigError
    p = tmp_path / 'tagged.yaml'
    p.write_text(_tagged(tmp_path, head), encoding='utf-8')
    with pytest.raises(ConfigError) as ei:
        loader(p)
    msg = str(ei.value)
    assert str(p) in msg and "key '<yaml>'" in msg, msg
    assert 'the tag !!python/object/apply:os.system on line' in msg, msg
    assert 'refused' in msg and 'yaml.safe_load' in msg, msg
    assert ei.value.key == '<yaml>'
    assert not (tmp_path / 'PWNED').exists(), 'the tagged command ran'


def test_model_file_is_json_data_not_code(tmp_path):
    """The style model is JSON read with json.loads: a 'python object' in it is just a string, and the schema
    check refuses it."""
    from hev_powertrain.errors import ConfigError
    from hev_style_recognizer import model_io
    p = tmp_path / 'm.json'
    p.write_text(json.dumps({'schema': '!!python/object/apply:os.system', 'version': 1}), encoding='utf-8')
    with pytest.raises(ConfigError, match=r"key 'schema': got '!!python/object/apply:os.system'"):
        model_io.load(p)
    assert not (tmp_path / 'PWNED').exists()
