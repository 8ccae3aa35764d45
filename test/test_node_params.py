"""One parameter table per node: the table is what the node declares, what its shipped params file documents (with
the same defaults) and what the controller's params-file loader accepts; one way to check a value."""
from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from hev_ecms_controller import config as ecms_config
from hev_node_base.params import BASE_PARAMS, RCLPY_PARAMS, base_param_names
from hev_plant_sim import params as plant_params
from hev_powertrain import params as P
from hev_style_recognizer import params as rec_params

ROOT = Path(__file__).resolve().parents[1]
TABLES = {'plant_sim': plant_params.PARAMS, 'style_recognizer': rec_params.PARAMS,
          'ecms_controller': ecms_config.node_params()}


@pytest.mark.parametrize('node', sorted(TABLES))
def test_the_shipped_params_file_documents_the_table_with_its_defaults(node):
    doc = yaml.safe_load((ROOT / 'config' / f'{node}.yaml').read_text())['/**']['ros__parameters']
    table = {p.name: p for p in TABLES[node]}
    assert set(doc) <= set(table) | set(base_param_names()), set(doc) - set(table) - set(base_param_names())
    assert set(table) <= set(doc), set(table) - set(doc)          # every row documented in the file
    for name, value in doc.items():
        row = table.get(name) or next(p for p in BASE_PARAMS if p.name == name)
        assert row.validate(value, node) == row.default, name      # and the file says what the table says
    assert len({p.name for p in (*BASE_PARAMS, *TABLES[node])}) == len(BASE_PARAMS) + len(TABLES[node])


def test_the_controller_loader_accepts_exactly_the_node_level_keys():
    node_rows = {p.name for p in ecms_config.NODE_PARAMS}
    assert set(ecms_config.NODE_KEYS) == node_rows | set(base_param_names())
    core = set(ecms_config.EcmsParams.__dataclass_fields__)
    assert core == set(ecms_config.CHECKS) and not core & set(ecms_config.NODE_KEYS)
    ok = ecms_config.EcmsParams.from_dict({'strategy': 'aecms_style', 'wait_for_nodes': 'x', 'publish_cdr': False,
                                           'time_mode': 'realtime', 'k_soc': 3})
    assert ok.strategy == 'aecms_style' and ok.k_soc == 3.0 and isinstance(ok.k_soc, float)
    with pytest.raises(ecms_config.EcmsConfigError, match="key 'qos_depth'"):    # no stale keys accepted
        ecms_config.EcmsParams.from_dict({'qos_depth': 10})


def test_checks_and_their_messages():
    num = P.number(0.0, 1.0)
    assert num(1) == 1.0 and isinstance(num(1), float) and num(0.5) == 0.5
    for bad in (True, 'x', float('nan'), float('inf'), -0.1, 1.5, None):
        with pytest.raises(P.BadValue, match=r'^a finite number in \[0, 1\]$'):
            num(bad)
    assert P.number(0.0, 60.0, lo_open=True, unit='s')(60) == 60.0
    with pytest.raises(P.BadValue, match=r'^a finite number in \(0, 60\] s$'):
        P.number(0.0, 60.0, lo_open=True, unit='s')(0.0)
    assert P.integer(-1, 10)(3) == 3
    for bad in (3.0, True, 11):
        with pytest.raises(P.BadValue, match=r'an integer in \[-1, 10\]'):
            P.integer(-1, 10)(bad)
    assert P.choice(('a', 'b'))('b') == 'b'
    with pytest.raises(P.BadValue, match='one of a, b'):
        P.choice(('a', 'b'))('c')
    with pytest.raises(P.BadValue, match='true or false'):
        P.boolean()(1)
    with pytest.raises(P.BadValue, match='a path'):
        P.string('a path')(3)
    row = P.Param('soc0', 0.6, num, 'initial SoC')
    with pytest.raises(P.NodeParamError) as ei:
        row.validate(float('nan'), 'plant_sim')
    assert str(ei.value) == "plant_sim parameters: key 'soc0': got nan, expected a finite number in [0, 1]"
    assert P.validate_table([row, P.Param('n', 1, P.integer(0, 5))], {'n': 4}, 'x') == {'soc0': 0.6, 'n': 4}


def test_every_row_of_every_table_accepts_its_default():
    for node, table in TABLES.items():
        for p in (*BASE_PARAMS, *table):
            assert p.validate(p.default, node) == p.default, (node, p.name)
            # read-only but the controller's tuning (issue 14, case 8)
            tunable = node == 'ecms_controller' and p.name in ecms_config.TUNABLE_PARAMS
            assert p.read_only != tunable and p.description, (node, p.name)


def test_each_node_declares_its_table_and_nothing_else(ros):
    from hev_ecms_controller.node import EcmsControllerNode
    from hev_plant_sim.node import PlantSimNode
    from hev_style_recognizer.node import StyleRecognizerNode
    from rclpy.parameter import Parameter
    for cls, node in ((PlantSimNode, 'plant_sim'), (StyleRecognizerNode, 'style_recognizer'),
                      (EcmsControllerNode, 'ecms_controller')):
        n = ros.add(cls(context=ros.context))
        declared = set(n.list_parameters([], 0).names)
        assert declared == {p.name for p in (*BASE_PARAMS, *TABLES[node])} | set(RCLPY_PARAMS), node
        assert all(n.describe_parameter(p.name).read_only == p.read_only for p in TABLES[node])
        assert n.publishes_cdr          # rmw_fastrtps here: the CDR path is the one every graph test runs
    plain = ros.add(PlantSimNode(context=ros.context, parameter_overrides=[Parameter('publish_cdr', value=False)]))
    assert not plain.publishes_cdr
