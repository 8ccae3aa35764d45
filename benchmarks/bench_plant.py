"""Plant-step and closed-loop timing (not a test): ``.venv/bin/python benchmarks/bench_plant.py``.

Budget (benchmarks/run_all.py): plant step <= 30 us median; a full CCBC offline run (plant + driver + controller)
should take a few seconds at most.
"""
import statistics
import time

from hev_powertrain.config import load_vehicle

from hev_plant_sim.controllers import engine_only_controller
from hev_plant_sim.cycle import load_cycle
from hev_plant_sim.drivers import load_driver
from hev_plant_sim.plant import Plant, PlantCommand
from hev_plant_sim.sim import run_offline


def bench_step(veh, n=20000, reps=5):
    p = Plant(veh, allow_soc_outside_window=True)
    p.reset(speed=8.0)
    cmds = [PlantCommand(350.0, 120.0, 0.0, True), PlantCommand(0.0, -300.0, 500.0, False),
            PlantCommand(300.0, -100.0, 0.0, True), PlantCommand(0.0, 150.0, 0.0, False)]
    per = []
    for _ in range(reps):
        samples = []
        for i in range(n // 100):
            c = cmds[i % 4]
            p.reset(speed=8.0)
            t0 = time.perf_counter()
            for _ in range(100):
                p.step(c, 0.4)
            samples.append((time.perf_counter() - t0) / 100)
        per.append(statistics.median(samples))
    return min(per) * 1e6


def bench_driver(veh, cyc):
    d = load_driver('moderate-2')
    d.reset(cyc, 0.02, veh)
    t0 = time.perf_counter()
    for _ in range(20000):
        d.step(0.0, 0.0, 0.0)
    return (time.perf_counter() - t0) / 20000 * 1e6


def main():
    veh = load_vehicle()
    cyc = load_cycle('ccbc')
    print(f'plant step median: {bench_step(veh):.1f} us  (budget 30 us)')
    print(f'driver step mean: {bench_driver(veh, cyc):.1f} us')
    for name in ('moderate-1', 'aggressive-1'):
        t0 = time.perf_counter()
        tr = run_offline(veh, cyc, load_driver(name), engine_only_controller(veh))
        dt = time.perf_counter() - t0
        print(f'full CCBC offline ({name}, {len(tr["time"])} steps, engine-only): {dt:.2f} s '
              f'({dt / len(tr["time"]) * 1e6:.1f} us/step incl. driver, controller, trace)')


if __name__ == '__main__':
    main()
