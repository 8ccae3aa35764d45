"""Issue 4: plant_sim (lockstep) + style_recognizer + ecms_controller (strategy ecms) in one executor, 60 s of the
CCBC. The recogniser publishes exactly one level per simulated second (STYLE_LEVEL and STYLE_ESTIMATE, estimate
stamps 1 s, 2 s, ... 60 s), the 30 idle seconds at the start give level 0, and the levels (and ΔP, sample counts)
equal those of the core StyleTracker fed with the pedal/accel/odom messages a subscriber received."""
from __future__ import annotations

import pytest

from hev_ecms_controller.node import EcmsControllerNode
from hev_msgs_py import topics as T
from hev_plant_sim.node import PlantSimNode
from hev_style_recognizer import model_io
from hev_style_recognizer.defaults import default_model_path
from hev_style_recognizer.node import StyleRecognizerNode
from hev_style_recognizer.tracker import StyleTracker

from integration_helpers import Monitor, overrides, run_plant, stamps, wait_matched

pytestmark = pytest.mark.slow

T_END = 60                        # s: 30 s standstill, then the cycle's first stop-and-go
S = 1_000_000_000
DT_NS = 20_000_000
N_STEPS = T_END * 50


def test_one_level_per_simulated_second_equal_to_the_tracker(ros):
    ctrl = ros.add(EcmsControllerNode(context=ros.context, parameter_overrides=overrides(strategy='ecms')))
    rec = ros.add(StyleRecognizerNode(context=ros.context,
                                      parameter_overrides=overrides(wait_for_nodes='ecms_controller')))
    mon = ros.add(Monitor(ros.context, (T.PEDAL, T.ACCEL, T.ODOM, T.STYLE_LEVEL, T.STYLE_ESTIMATE)))
    plant = PlantSimNode(context=ros.context, parameter_overrides=overrides(
        t_end=float(T_END), wait_for_nodes='ecms_controller,style_recognizer'))
    # the plant waits for the controller and the recogniser itself; the test also holds it until the monitor
    # is matched (it is no contract node), and the recogniser's outputs reach both the controller and the monitor
    wait_matched(ros, [(t, plant.contract_pubs[t], 3) for t in (T.PEDAL, T.ODOM)] + [(T.ACCEL, plant.contract_pubs[T.ACCEL], 2),
                      ('level', rec.contract_pubs[T.STYLE_LEVEL], 1), ('estimate', rec.contract_pubs[T.STYLE_ESTIMATE], 2)])
    wall = run_plant(ros, plant, timeout=55.0)
    ros.spin_until(lambda: len(mon.got[T.STYLE_ESTIMATE]) >= T_END and len(mon.got[T.STYLE_LEVEL]) >= T_END
                   and mon.got[T.ODOM] and mon.got[T.ODOM][-1].stamp_ns == N_STEPS * DT_NS, 10.0,
                   f'{T_END} estimates and the final state')
    ros.spin_for(0.3)                                          # nothing more arrives

    est, levels = mon.got[T.STYLE_ESTIMATE], mon.got[T.STYLE_LEVEL]
    # exactly one per simulated second, stamped at the end of its period
    assert stamps(est) == [k * S for k in range(1, T_END + 1)]
    assert levels == [e.level for e in est]
    assert rec.published == T_END
    # idle: the bus stands still for the first 30 s -> level 0; it drives afterwards and gets real levels
    assert [e.level for e in est[:30]] == [0] * 30
    assert any(e.level != 0 for e in est[30:])
    assert all(-3 <= e.level <= 3 for e in est)

    # the core on the samples as the monitor received them (joined by stamp, in stamp order)
    ped, acc, odo = (mon.by_stamp(t) for t in (T.PEDAL, T.ACCEL, T.ODOM))
    assert sorted(ped) == sorted(acc) == sorted(odo) == [k * DT_NS for k in range(N_STEPS + 1)]
    tracker = StyleTracker(model_io.load(default_model_path()))
    want = []
    for s in sorted(ped):
        want += tracker.add(s, ped[s].throttle, acc[s].accel, odo[s].speed, ped[s].brake)
    assert len(want) == T_END
    assert est == want                                         # stamps, levels, ΔP bit for bit, sample counts
    assert ctrl.sync.style_timeouts == 0 and ctrl.answered >= N_STEPS
    print(f'recogniser chain, 60 s CCBC: {wall:.1f} s wall; levels {[e.level for e in est[29:]]}')
