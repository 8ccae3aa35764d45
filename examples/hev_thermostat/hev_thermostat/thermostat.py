"""A rule-based thermostat strategy (charge depleting / charge sustaining) as a plug-in of hev_ecms_controller.

The classic baseline of hybrid energy management: no optimisation, a state machine on the battery's SoC.

* **Charge depleting** (SoC above ``soc_low``): the bus drives electrically; the engine runs only when the
  traction demand exceeds ``p_engine_on_w`` (then it follows the demand: the engine is efficient at high load,
  and the motor alone would drain the battery), or when the motor alone cannot meet the demand (the controller
  forces the start).
* **Charge sustaining** (entered when SoC falls below ``soc_low``, left when it rises above ``soc_high``): the
  engine runs whenever it can (input speed within its range) at the torque of its best efficiency at the current
  speed (its BSFC-optimal line, from the vehicle's own map), at least the demand; the motor turns the surplus
  into charge.
* A started engine stays on for at least ``min_on_s`` (no start/stop chatter around the power threshold).

Braking is the controller's regenerative-braking rule (Eq. 31 with δ = 1: ``style_regen = False``). ``ef``
returns s0: the thermostat uses no equivalence factor; s0 is what the controller reports and charges its
predicted cost with.
"""
from __future__ import annotations

import numpy as np

from hev_ecms_controller.registry import SplitChoice, Strategy


class Thermostat(Strategy):
    """Rule-based thermostat: electric above soc_low, engine on its best-BSFC line until soc_high (CD-CS)."""

    summary = 'rule-based thermostat (charge depleting / charge sustaining), engine on its best-BSFC line'
    uses_style = False
    style_regen = False

    def __init__(self, ctx, soc_low=None, soc_high=None, p_engine_on_w=60e3, min_on_s=3.0):
        super().__init__(ctx)
        if ctx.vehicle is None:
            raise ValueError('thermostat needs the vehicle (its engine map gives the best-BSFC line)')
        # The band sits around SoC_ref: 0.08 below it (0.52 at SoC_ref = 0.6, 0.2 above the bottom of the battery
        # window 0.3 with its 0.02 controller margin, so an aggressive launch sequence in sustaining mode cannot
        # reach it) up to 0.03 above it; 0.11 SoC of a 70 Ah / 650 V pack is ~5 kWh per charging phase, a few
        # phases per CCBC.
        self.soc_low = float(ctx.soc_ref - 0.08 if soc_low is None else soc_low)
        self.soc_high = float(ctx.soc_ref + 0.03 if soc_high is None else soc_high)
        if not 0.0 < self.soc_low < self.soc_high < 1.0:
            raise ValueError(f'thermostat: need 0 < soc_low < soc_high < 1, got {self.soc_low}, {self.soc_high}')
        # 60 kW at the gearbox input: about half the 125 kW engine's power, where a diesel is near its best BSFC;
        # below it, electric driving (paid back later at s0 ~ 2.6, i.e. ~39 % fuel-to-wheel) beats a part-load
        # engine (BSFC > 230 g/kWh below ~40 % load on the shipped map)
        self.p_engine_on_w = float(p_engine_on_w)
        self.min_on_s = float(min_on_s)      # like the ECMS's min_on_time_s (config/ecms_controller.yaml)
        eng = ctx.vehicle.engine
        # best-BSFC torque per speed: on a 25 rpm grid, the torque of minimum BSFC among 5 %..100 % of full load
        n = np.arange(eng.n_idle_rpm, eng.n_max_rpm + 1e-9, 25.0)
        frac = np.linspace(0.05, 1.0, 96)
        tmax = np.asarray(eng.t_max(n), dtype=float)
        t = tmax[:, None] * frac[None, :]
        b = np.asarray(eng.bsfc(np.repeat(n, frac.size), t.ravel()), dtype=float).reshape(t.shape)
        b[~np.isfinite(b) | (b <= 0)] = np.inf
        self._n_axis = n
        self._t_opt = t[np.arange(n.size), np.argmin(b, axis=1)]
        self.charging = False

    def reset(self):
        self.charging = False

    def t_opt(self, n_rpm: float) -> float:
        """Engine torque of best efficiency at input speed n [N·m]."""
        return float(np.interp(n_rpm, self._n_axis, self._t_opt))

    def ef(self, soc, level):
        return self.ctx.s0

    def split(self, req):
        # the thermostat's state: charge sustaining below soc_low until soc_high
        if self.charging and req.soc >= self.soc_high:
            self.charging = False
        elif not self.charging and req.soc <= self.soc_low:
            self.charging = True
        if not req.engine_can_run:
            return SplitChoice(False, 0.0)              # below idle speed: electric (the controller forces it)
        p_dem = req.t_demand * req.n_rpm * (np.pi / 30.0)     # demand power at the gearbox input [W]
        if self.charging:
            return SplitChoice(True, max(self.t_opt(req.n_rpm), req.t_demand))
        if p_dem > self.p_engine_on_w:
            return SplitChoice(True, req.t_demand)      # load following; the controller caps it at full load
        if req.engine_on and req.time_in_state_s < self.min_on_s:
            return SplitChoice(True, req.t_demand)      # minimum on time: keep running, battery-neutral
        return SplitChoice(False, 0.0)
