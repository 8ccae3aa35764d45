"""Strategy tokens -> the strategy variants a batch runs (shared by hev-sweep and hev-study).

A token names a controller strategy (hev_ecms_controller.strategies) and how the batch sets it up:
``ecms_fixed`` = constant EF s = ``ecms_fixed_s`` (Table III); ``ecms`` = constant EF s0 (given, e.g. the paper's
2.6 of Tables IV-V, or <= 0: derived from the maps);
``aecms_soc`` = Eq. 29; ``aecms_style`` = Eq. 30, once per lambda; ``aecms_style_soc`` = both (ours).  The
resolution is ``resolve_token`` alone (a strategy registry can replace it).
"""
from __future__ import annotations

from dataclasses import dataclass, replace

STRATEGY_TOKENS = ('ecms_fixed', 'ecms', 'aecms_soc', 'aecms_style', 'aecms_style_soc')


@dataclass(frozen=True)
class Variant:
    key: str              # stable name used in tables and metrics.json
    strategy: str         # hev_ecms_controller strategy
    s0: float             # <= 0: derived from the maps
    lambda_style: float
    title: str

    def spec(self, driver, cfg, **kw):
        """RunSpec of this variant for ``driver`` under a sweep config (cycle, t_end, soc0) and ``kw``."""
        from ..offline import RunSpec
        return RunSpec(driver=driver, strategy=self.strategy, lambda_style=self.lambda_style, s0=self.s0,
                       cycle=cfg.cycle, t_end=cfg.t_end, soc0=cfg.soc0, **kw)


def lam_key(lam):
    return f'{lam:g}'


def resolve_token(tok, lambdas, ecms_fixed_s=2.5, style_soc_lambda=0.15, s0=0.0) -> list[Variant]:
    """The variants of one strategy token (``lambdas``: the Eq. 30 gains of aecms_style; ``s0`` > 0: a fixed base
    EF for the adaptive strategies and ``ecms``, <= 0 derived).  ValueError for an unknown token."""
    sfx = '' if s0 <= 0 else f'_s{s0:g}'
    if tok == 'ecms_fixed':
        return [Variant(f'ecms_s{ecms_fixed_s:g}', 'ecms', ecms_fixed_s, 0.0, f'ECMS (s = {ecms_fixed_s:g})')]
    if tok == 'ecms':
        return [Variant('ecms_s0' if s0 <= 0 else f'ecms_s{s0:g}', 'ecms', s0, 0.0,
                        'ECMS (s0)' if s0 <= 0 else f'ECMS (s = {s0:g})')]
    if tok == 'aecms_soc':
        return [Variant(f'aecms_soc{sfx}', 'aecms_soc', s0, 0.0, 'AECMS-SoC (Eq. 29)')]
    if tok == 'aecms_style':
        return [Variant(f'aecms_style_l{lam_key(lam)}{sfx}', 'aecms_style', s0, lam, f'AECMS-style λ={lam:g}')
                for lam in sorted(set(lambdas))]
    if tok == 'aecms_style_soc':
        lam = style_soc_lambda
        return [Variant(f'aecms_style_soc_l{lam_key(lam)}{sfx}', 'aecms_style_soc', s0, lam,
                        f'AECMS-style+SoC λ={lam:g}')]
    raise ValueError(f'unknown strategy token {tok!r}, expected one of {", ".join(STRATEGY_TOKENS)}')


def build_variants(cfg) -> list[Variant]:
    """The strategy variants of a sweep, in the fixed order of STRATEGY_TOKENS then lambda.  ``cfg.strategy_s0``
    (config ``sweep.s0``; 2.6 = the paper's Tables IV-V) is the s0 of every variant but ecms_fixed (<= 0: derived).
    The keys name the variant's role whatever s0 is (``ecms_s0`` = the ECMS at the sweep's s0), so the tables,
    claims and metrics.json of a sweep keep their names."""
    s0 = cfg.strategy_s0 if cfg.strategy_s0 > 0 else 0.0
    out = []
    for tok in STRATEGY_TOKENS:
        if tok not in cfg.strategies:
            continue
        for v in resolve_token(tok, cfg.lambdas, cfg.ecms_fixed_s, cfg.style_soc_lambda):
            if tok == 'ecms_fixed':
                out.append(v)
            else:
                title = f'ECMS (s0{f" = {s0:g}" if s0 > 0 else ""})' if tok == 'ecms' else v.title
                out.append(replace(v, s0=s0, title=title))
    return out


def driver_group(name: str, truth_share=None) -> str:
    """'moderate' / 'aggressive': the paper's labelling of its drivers (names moderate-* / aggressive-*), else the
    measured ground-truth aggressive share (>= 0.5: aggressive)."""
    if name.startswith('moderate'):
        return 'moderate'
    if name.startswith('aggressive'):
        return 'aggressive'
    return 'aggressive' if truth_share is not None and truth_share >= 0.5 else 'moderate'


def demand_variant(variants) -> str:
    """The run whose delivered torque is the DP's demand: ECMS(s0) if the sweep has it, else the first."""
    keys = [v.key for v in variants]
    return 'ecms_s0' if 'ecms_s0' in keys else keys[0]
