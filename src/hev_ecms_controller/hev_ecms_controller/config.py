"""Controller parameters (config/ecms_controller.yaml, a ROS 2 params file) and their validation."""
import dataclasses
import math
import os

try:  # one exception class for every config mistake in the project (PLAN.md)
    from hev_powertrain.errors import ConfigError
except ImportError:  # pragma: no cover - hev_powertrain not installed
    class ConfigError(ValueError):
        def __init__(self, file, key, got, expected):
            self.file, self.key, self.got, self.expected = str(file), str(key), got, str(expected)
            super().__init__(f"{self.file}: key '{self.key}': got {got!r}, expected {self.expected}")

from .registry import check_strategy


class EcmsConfigError(ConfigError):
    """A mistake in the controller's params: "<file>: key '<key>': got <value>, expected <what>"."""


# Keys of the same params file that the ROS node (not the core) consumes; accepted and ignored here.
NODE_KEYS = ('use_sim_time', 'vehicle_config', 'warn_throttle_s', 'qos_depth', 'time_mode', 'style_sync',
             'style_timeout_s', 'period_s', 'input_max_age_s', 'wait_for_nodes')


#: allowed range of every numeric parameter (EcmsParams.validate)
_RANGES = {
    'lambda_style': (0.0, 1.0), 'k_soc': (0.0, 50.0), 'soc_ref': (0.0, 1.0),
    'ef_min': (1e-3, 100.0), 'ef_max': (1e-3, 100.0), 'q_lhv_j_per_g': (-1e9, 1e5),
    'min_on_time_s': (0.0, 600.0), 'min_off_time_s': (0.0, 600.0), 'start_penalty_g': (0.0, 100.0),
    'delta_aggressive': (0.0, 5.0), 'delta_moderate': (0.0, 5.0), 'dt': (1e-4, 1.0),
    'v_max_mps': (1.0, 200.0), 's0': (-1e9, 100.0), 'regen_min_rpm': (0.0, 10000.0),
    'soc_window_margin': (0.0, 0.2),
}


@dataclasses.dataclass(frozen=True)
class EcmsParams:
    # --- equivalence factor ---------------------------------------------------------------------------
    strategy: str = 'ecms'            # a registered strategy (registry.available_strategies())
    s0: float = 0.0                   # <= 0: derive from the model (strategies.derive_s0, Eq. 29 constant
                                      # part); paper: 2.5 (Table III), 2.6 (Tables IV–V)
    lambda_style: float = 0.15        # Eq. 30; paper tried 0.05/0.10/0.15, 0.15 best (Tables IV–V)
    k_soc: float = 2.0                # Eq. 29 gain (ours): a 0.2 SoC deviation (edge of a 0.4–0.8 window)
                                      # moves s by 0.4, the same reach as λ·|S|max = 0.45 of Eq. 30
    soc_ref: float = 0.6              # Eq. 29/32 SoC_r = 0.6 (paper, Section V)
    ef_min: float = 0.5               # EF clamp (ours): keeps any strategy/input combination physical
    ef_max: float = 6.0               # (s0 ≈ 2.6 ± a few tenths in practice)
    q_lhv_j_per_g: float = 0.0        # Q_LHV of Eq. 27 [J/g]; <= 0: the vehicle's engine.fuel_lhv_j_per_g
                                      # (one source of truth).  Diesel ≈ 42.6 MJ/kg: DOE AFDC/GREET diesel
                                      # LHV 128 450 Btu/gal = 35.8 MJ/L, at 0.84 kg/L (EN 590 density
                                      # 0.82–0.845 kg/L) -> 42.6 MJ/kg
    # --- optimiser --------------------------------------------------------------------------------------
    n_candidates: int = 41            # uniform engine-torque candidates over the feasible interval (plus
                                      # the map breakpoints and both interval ends, see ecms.py)
    # --- engine start/stop hysteresis -----------------------------------------------------------------
    min_on_time_s: float = 3.0        # ours: a diesel should not be stopped within a few s of a start
    min_off_time_s: float = 2.0       # ours: no voluntary restart within 2 s of a stop
    start_penalty_g: float = 0.5      # ours: extra fuel of a start (cranking + enrichment) ≈ 1–2 s of
                                      # idle fuel of a 7-L diesel; amortised over min_on_time_s
    soc_window_margin: float = 0.02    # ours: the controller's SoC window is the battery's shrunk by this on both
                                      # sides; 0.02 SoC = 3.3 MJ = 9 min of the 6 kW auxiliary load at standstill
                                      # with the engine off, which a P2 hybrid cannot recharge
    launch_below_soc_min: bool = True  # ours: see ecms.py (SoC window) — a P2 bus without a clutch-slip
                                      # model can only launch on the motor below the engine idle speed
    # --- regenerative braking (Eq. 31) ----------------------------------------------------------------
    delta_aggressive: float = 1.2     # δ_a (paper Section IV-C)
    delta_moderate: float = 1.0       # δ_m (paper Section IV-C)
    style_regen: str = 'auto'         # 'auto': the style-dependent δ (Eq. 31) is part of the paper's
                                      # AECMS-style proposal, so it is on for aecms_style(_soc) and off
                                      # (δ = δ_m always) for ecms / aecms_soc; 'on' / 'off' force it
    regen_min_rpm: float = 100.0      # ours: below 100 rpm at the motor (≈1 km/h in 2nd gear) there is
                                      # nothing to recover and a PMSM cannot hold a stopped bus without
                                      # drawing current: friction brakes only
    # --- timing / input validation --------------------------------------------------------------------
    dt: float = 0.02                  # controller period [s]: 50 Hz like the plant and the data (Sec. III)
    v_max_mps: float = 40.0           # speeds above 144 km/h are rejected as sensor faults (bus ≤ ~80 km/h)

    @classmethod
    def from_dict(cls, d, source='<dict>', ignore=NODE_KEYS):
        """Validated params from a flat dict; unknown keys (other than ``ignore``) are errors."""
        if not isinstance(d, dict):
            raise EcmsConfigError(source, 'ros__parameters', d, 'a mapping')
        fields = {f.name: f for f in dataclasses.fields(cls)}
        kw = {}
        for key in sorted(d):
            val = d[key]
            if key in ignore:
                continue
            if key not in fields:
                raise EcmsConfigError(source, key, val, 'a known parameter: ' + ', '.join(sorted(fields)))
            kw[key] = val
        p = cls(**kw)
        p.validate(source)
        return p

    def validate(self, source='<params>'):
        def err(key, val, what):
            raise EcmsConfigError(source, key, val, what)

        for f in dataclasses.fields(self):
            val = getattr(self, f.name)
            if f.name == 'strategy':
                problem = check_strategy(val)          # any registered strategy (registry.py)
                if problem:
                    err(f.name, val, problem)
                continue
            if f.name == 'style_regen':
                if val not in ('auto', 'on', 'off'):
                    err(f.name, val, "one of auto, on, off")
                continue
            if f.name == 'launch_below_soc_min':
                if not isinstance(val, bool):
                    err(f.name, val, 'true or false')
                continue
            if f.name == 'n_candidates':
                if not isinstance(val, int) or isinstance(val, bool) or not 3 <= val <= 2001:
                    err(f.name, val, 'an integer in [3, 2001]')
                continue
            if not isinstance(val, (int, float)) or isinstance(val, bool) or not math.isfinite(val):
                lo_hi = _RANGES.get(f.name)
                err(f.name, val, 'a finite number' + (f' in [{lo_hi[0]}, {lo_hi[1]}]' if lo_hi else ''))
        rng = _RANGES
        for key in sorted(rng):
            lo, hi = rng[key]
            val = float(getattr(self, key))
            if not lo <= val <= hi:
                err(key, getattr(self, key), f'a number in [{lo}, {hi}]')
        if 0 < self.q_lhv_j_per_g < 1e4:
            err('q_lhv_j_per_g', self.q_lhv_j_per_g, '<= 0 (from the vehicle) or a heating value in [1e4, 1e5] J/g')
        if self.ef_min > self.ef_max:
            err('ef_max', self.ef_max, f'>= ef_min ({self.ef_min})')
        if self.s0 > 0 and not self.ef_min <= self.s0 <= self.ef_max:
            err('s0', self.s0, f'<= 0 (derive) or within [ef_min, ef_max] = [{self.ef_min}, {self.ef_max}]')


def default_params_path():
    try:
        from hev_powertrain.paths import config_path
        return config_path('ecms_controller.yaml')
    except ImportError:  # pragma: no cover
        here = os.path.dirname(os.path.abspath(__file__))
        return os.path.normpath(os.path.join(here, '..', '..', '..', 'config', 'ecms_controller.yaml'))


def load_params(path=None, ignore=NODE_KEYS):
    """EcmsParams from a ROS 2 params file (``/**: ros__parameters:`` or ``ecms_controller: ...``)."""
    path = str(path) if path is not None else str(default_params_path())
    # safe loading only (data, never code): unreadable file / YAML error / refused tag / non-mapping -> EcmsConfigError
    from hev_powertrain.config import load_yaml
    doc = load_yaml(path, EcmsConfigError, "a ROS 2 params file (a mapping '/**: ros__parameters: ...')")
    for node_key in ('/**', 'ecms_controller', '/ecms_controller'):
        if node_key in doc:
            sec = doc[node_key]
            if not isinstance(sec, dict) or 'ros__parameters' not in sec:
                raise EcmsConfigError(path, node_key, sec, "a mapping with 'ros__parameters'")
            return EcmsParams.from_dict(sec['ros__parameters'] or {}, f'{path} [{node_key}.ros__parameters]',
                                        ignore)
    raise EcmsConfigError(path, '/**', f'top-level keys {sorted(doc)}', "'/**' or 'ecms_controller'")
