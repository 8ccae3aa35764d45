"""Issue 28: the realtime nodes' warm-up runs their per-step code on throwaway copies before the clock starts, and
changes nothing of the run: the plant's loop built after it (from the same driver, reset by the loop) and the
controller's own core give the same numbers as without it."""
from __future__ import annotations

import dataclasses

from hev_ecms_controller.config import load_params
from hev_ecms_controller.ecms import EcmsController
from hev_ecms_controller.warmup import warm_controller
from hev_msgs_py import cdr, cdr_write
from hev_msgs_py import topics as T
from hev_msgs_py.data import TorqueCommand
from hev_msgs_py.join import InputJoin, RejectionLog
from hev_plant_sim.cycle import load_cycle
from hev_plant_sim.drivers import load_driver
from hev_plant_sim.loop import PlantLoop
from hev_plant_sim.warmup import warm_plant
from hev_powertrain.config import load_vehicle

_INPUTS = {T.PEDAL: cdr.pedal, T.ODOM: cdr.odom_motion, T.BATTERY: cdr.battery, T.POWERTRAIN: cdr.powertrain}


def _run(loop, n=1800):
    out = []
    for _ in range(n):
        o = loop.observe()
        out.append((o.pedal, o.motion, o.battery.soc))
        loop.apply(TorqueCommand(o.pedal.stamp_ns, 200.0 if o.motion.speed > 1 else 0.0, 20.0, 0.0, True))
    return out


def test_the_plant_warm_up_leaves_the_run_as_it_would_have_been():
    veh, cyc = load_vehicle(), load_cycle('ccbc')
    ref = _run(PlantLoop(veh, cyc, load_driver('moderate-3'), t_end=60.0))
    driver = load_driver('moderate-3')
    writers = [(t, w) for t in (T.PEDAL, T.ODOM, T.BATTERY, T.POWERTRAIN, T.PLANT_DIAGNOSTICS, T.CLOCK)
               if (w := cdr_write.writer(t)) is not None]
    took = warm_plant(lambda: PlantLoop(veh, cyc, driver, t_end=60.0), writers)
    assert took > 0.0
    assert _run(PlantLoop(veh, cyc, driver, t_end=60.0)) == ref      # bit for bit: the driver was reset


def _decide(core):
    out = []
    for k in range(300):
        core.set_style_level((k // 50) % 3 - 1)
        out.append(core.step(0.5 if k % 40 < 25 else 0.0, 0.0 if k % 40 < 30 else 0.4, 2.0 + 0.03 * k,
                             1 + (k // 80), 0.55 + 0.0002 * k))
    return out


def test_the_controller_warm_up_runs_a_throwaway_core_and_the_contract_path():
    veh = load_vehicle()
    params = dataclasses.replace(load_params(), strategy='aecms_style')
    ref = _decide(EcmsController(veh, params))                        # before any warm-up
    made = []

    def make():
        made.append(EcmsController(veh, params))
        return made[-1]
    writers = {t: cdr_write.writer(t) for t in (*_INPUTS, T.TORQUE_CMD)}
    joined = []

    class Join(InputJoin):
        def take_ready(self):
            joined.append(1)
            return super().take_ready()
    took = warm_controller(make, _INPUTS, writers,
                           lambda: Join(_INPUTS, RejectionLog(lambda _m: None), 'step', step_ns=20_000_000,
                                        in_order=True, max_skip=5))
    assert took > 0.0 and len(made) == 1 and len(joined) == 8          # eight joined steps through the readers
    assert made[0].engine_starts > 0                                    # the throwaway core was driven
    # a core of the run (the same vehicle object) decides after the warm-up exactly as before it
    assert _decide(EcmsController(veh, params)) == ref


def test_the_recognizer_warm_up_closes_periods_on_a_throwaway_tracker_and_leaves_the_run_alone():
    from hev_style_recognizer import model_io
    from hev_style_recognizer.defaults import default_model_path
    from hev_style_recognizer.tracker import StyleTracker
    from hev_style_recognizer.warmup import WARM_SAMPLES, warm_recognizer
    model = model_io.load(default_model_path())

    def drive(tr):
        out = []
        for k in range(400):
            out += tr.add(k * 20_000_000, 0.5 if k % 60 < 30 else 0.0, 0.6 if k % 60 < 30 else -0.8,
                          0.1 * (k % 60), 0.0 if k % 60 < 30 else 0.3)
        return out
    ref = drive(StyleTracker(model))                                   # before any warm-up
    made, closed = [], []

    class Probe(StyleTracker):
        def add(self, *a, **k):
            got = super().add(*a, **k)
            closed.extend(got)
            return got
    readers = {T.PEDAL: cdr.pedal, T.ACCEL: cdr.accel_motion, T.ODOM: cdr.odom_motion}
    read = []
    took = warm_recognizer(lambda: made.append(Probe(model)) or made[-1],
                           {t: (lambda raw, r=r: read.append(r(raw))) for t, r in readers.items()},
                           {t: cdr_write.writer(t) for t in readers})
    assert took > 0.0 and len(made) == 1
    assert len(closed) == WARM_SAMPLES // 50                           # the periods closed by a sample (T = 1 s)
    assert len(read) == 3 * WARM_SAMPLES                               # every sample through the contract's readers
    assert drive(StyleTracker(model)) == ref and ref                   # the run's tracker: as without the warm-up
