"""The packages under src/ build with colcon as on a stock Jazzy install, into the layout `ros2 run` expects."""
import ast
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / 'src'
PACKAGES = sorted(p.name for p in SRC.iterdir() if (p / 'package.xml').exists())
NODES = {'hev_plant_sim': 'plant_sim', 'hev_style_recognizer': 'style_recognizer',
         'hev_ecms_controller': 'ecms_controller'}


def console_scripts(pkg: str) -> list[str]:
    """Executable names declared in a package's setup.py (parsed, not executed)."""
    tree = ast.parse((SRC / pkg / 'setup.py').read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Dict):
            for k, v in zip(node.keys, node.values):
                if isinstance(k, ast.Constant) and k.value == 'console_scripts':
                    return [e.value.split('=')[0].strip() for e in v.elts]
    return []


def test_every_package_is_a_format3_ament_python_package():
    assert {'hev_msgs_py', 'hev_plant_sim', 'hev_style_recognizer', 'hev_ecms_controller'} <= set(PACKAGES)
    for pkg in PACKAGES:
        root = ET.parse(SRC / pkg / 'package.xml').getroot()
        assert root.tag == 'package' and root.get('format') == '3', pkg
        assert root.findtext('name') == pkg
        assert root.find('export/build_type').text == 'ament_python', pkg
        assert (SRC / pkg / 'resource' / pkg).is_file(), pkg
        cfg = (SRC / pkg / 'setup.cfg').read_text()
        assert f'install_scripts=$base/lib/{pkg}' in cfg, pkg
        deps = {e.text for e in root.iter() if e.tag.endswith('depend')}
        src_imports = ' '.join(p.read_text() for p in (SRC / pkg / pkg).rglob('*.py'))
        for ros_dep in ('rclpy', 'numpy', 'scipy', 'yaml', 'matplotlib'):
            if f'import {ros_dep}' in src_imports or f'from {ros_dep}' in src_imports:
                key = ros_dep if ros_dep == 'rclpy' else f'python3-{ros_dep}'
                assert key in deps, f'{pkg} imports {ros_dep} but package.xml lacks <exec_depend>{key}'
    for pkg, exe in NODES.items():
        assert exe in console_scripts(pkg)


@pytest.mark.skipif(shutil.which('colcon', path=os.path.dirname(sys.executable)) is None,
                    reason='colcon not installed in this environment')
def test_colcon_build_installs_ros2_run_layout(tmp_path):
    colcon = shutil.which('colcon', path=os.path.dirname(sys.executable))
    # build from a copy so the test never writes build artefacts into the source tree
    shutil.copytree(ROOT / 'src', tmp_path / 'ws' / 'src', ignore=shutil.ignore_patterns('*.egg-info', '__pycache__'))
    shutil.copytree(ROOT / 'config', tmp_path / 'ws' / 'config')
    shutil.copytree(ROOT / 'examples', tmp_path / 'ws' / 'examples', ignore=shutil.ignore_patterns('*.egg-info',
                                                                                                 '__pycache__'))
    ws = tmp_path / 'ws'
    proc = subprocess.run([colcon, '--log-base', str(ws / 'log'), 'build', '--base-paths', 'src', 'examples',
                           '--build-base', 'build', '--install-base', 'install'],
                          cwd=ws, capture_output=True, text=True, timeout=400, env=dict(os.environ))
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    inst = ws / 'install'
    for pkg in PACKAGES:
        assert (inst / pkg / 'share' / pkg / 'package.xml').is_file(), pkg
        assert (inst / pkg / 'share' / 'ament_index' / 'resource_index' / 'packages' / pkg).is_file(), pkg
        for exe in console_scripts(pkg):
            path = inst / pkg / 'lib' / pkg / exe
            assert path.is_file() and os.access(path, os.X_OK), f'ros2 run {pkg} {exe}: {path} missing'
    # the example strategy plug-in is a colcon package too, and its entry point is installed for the registry
    assert (inst / 'hev_thermostat' / 'share' / 'hev_thermostat' / 'package.xml').is_file()
    eps = list((inst / 'hev_thermostat').glob('lib/python3*/site-packages/hev_thermostat*/entry_points.txt'))
    assert eps and 'thermostat = hev_thermostat.thermostat:Thermostat' in eps[0].read_text()
    # each package's defaults are installed beside it
    assert (inst / 'hev_plant_sim' / 'share' / 'hev_plant_sim' / 'config' / 'cycles' / 'ccbc.csv').is_file()
    # the launch file of the graph is installed, and everything it names exists in the install tree
    launch = inst / 'hev_experiments' / 'share' / 'hev_experiments' / 'launch' / 'hev_graph.launch.xml'
    assert launch.is_file()
    check_launch_file(launch, inst)
    # the installed contract imports from the install tree (PYTHONPATH as colcon's setup scripts would set it)
    site = next((inst / 'hev_msgs_py' / 'lib').glob('python3*/site-packages'))
    env = dict(os.environ, PYTHONPATH=str(site))
    out = subprocess.run([sys.executable, '-c', 'import hev_msgs_py, sys; print(hev_msgs_py.__file__)'],
                         capture_output=True, text=True, env=env, cwd=tmp_path, timeout=60)
    assert out.returncode == 0 and str(inst) in out.stdout, out.stderr


def check_launch_file(launch: Path, inst: Path):
    """Every <node pkg exec> of the launch file is an installed executable, every <param from> an installed file."""
    import re
    root = ET.parse(launch).getroot()
    nodes = root.findall('node')
    assert {n.get('exec') for n in nodes} >= {'plant_sim', 'style_recognizer', 'ecms_controller', 'hev_bag_record'}
    for n in nodes:
        pkg, exe = n.get('pkg'), n.get('exec')
        assert (inst / pkg / 'lib' / pkg / exe).is_file(), f'launch names {pkg}/{exe}, not installed'
        for prm in n.findall('param'):
            src = prm.get('from')
            if src is None:
                assert prm.get('name') and prm.get('value') is not None
                continue
            m = re.fullmatch(r'\$\(find-pkg-share (\w+)\)/(.+)', src)
            assert m, src
            path = inst / m[1] / 'share' / m[1] / m[2]
            assert path.is_file(), f'launch names parameters file {src} -> {path}, not installed'
            import yaml
            doc = yaml.safe_load(path.read_text())
            assert 'ros__parameters' in doc['/**'], path
        declared = {a.get('name') for a in root.findall('arg')}
        used = set(re.findall(r'\$\(var (\w+)\)', launch.read_text()))
        assert used <= declared, used - declared
