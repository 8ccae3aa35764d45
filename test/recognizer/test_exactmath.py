"""Training is reproducible on every machine: exactly / correctly rounded numerics (hev_style_recognizer.exactmath)."""
import hashlib
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from hev_style_recognizer import exactmath as xm

# a fit on synthetic data whose model text is hashed; run in this process and in children with other CPU dispatch
_FIT = '''
import hashlib, numpy as np
from hev_style_recognizer.estimator import StyleRecognizer
from hev_style_recognizer import model_io
r = np.random.Generator(np.random.PCG64(7))
n = 20000
X = np.column_stack([np.clip(np.r_[r.normal(0.25, 0.1, n), r.normal(0.6, 0.25, n)], 0, 1),
                     np.r_[r.normal(0.0, 0.3, n), r.normal(0.3, 0.9, n)],
                     np.r_[r.normal(-1.5, 0.4, n), r.normal(-0.8, 0.6, n)]])
y = np.r_[np.zeros(n, int), np.ones(n, int)]
m = StyleRecognizer(features=('throttle', 'accel', 'log_pedal_rate')).fit(X, y)
print(hashlib.sha256(model_io.dumps(m).encode()).hexdigest())
'''


def test_correctly_rounded_functions():
    x = np.array([1e-300, 0.1, 0.5, 1.0, 2.0, 10.0, 1e300])
    assert np.array_equal(xm.log(x[None, :]), xm.log(x)[None, :])          # shape kept
    assert xm.log(np.array([1.0]))[0] == 0.0 and xm.log_scalar(math.e) == 1.0
    assert np.max(np.abs(xm.log(x) - np.log(x)) / np.abs(np.log(x[x != 1.0])).min()) < 1e-15
    assert xm.exp(np.array([0.0, -800.0]))[0] == 1.0 and xm.exp(np.array([-800.0]))[0] == 0.0
    assert xm.exp(np.array([-745.0]))[0] == 5e-324                          # subnormal, correctly rounded
    assert xm.power(32.0, 0.2) == 2.0
    with pytest.raises(ValueError, match='> 0'):
        xm.log(np.array([1.0, 0.0]))


def test_sums_are_exactly_rounded_whatever_the_order():
    v = [1e16, 1.0, -1e16, 1.0] * 1000
    assert xm.mean(v) == 0.5 and xm.mean(v[::-1]) == 0.5                  # naive left-to-right sums give 0
    assert xm.std([1.0, 2.0, 3.0, 4.0], ddof=1) == math.sqrt(5.0 / 3.0)
    assert xm.row_sums(np.array([[1e16, 1.0, -1e16], [0.1, 0.2, 0.3]])).tolist() == [1.0, math.fsum([0.1, 0.2, 0.3])]


def test_convolution_matches_numpy_and_is_aligned():
    r = np.random.Generator(np.random.PCG64(1))
    s = r.random(500)
    k = np.exp(-0.5 * np.linspace(-4, 4, 101) ** 2)
    got = xm.convolve_same_centered(s, k)
    ref = np.convolve(s, k, mode='full')[50:550]
    assert np.max(np.abs(got - ref) / ref) < 1e-13
    impulse = np.zeros(9)
    impulse[4] = 1.0
    assert xm.convolve_same_centered(impulse, np.array([1.0, 2.0, 3.0])).tolist() == [0, 0, 0, 1, 2, 3, 0, 0, 0]
    with pytest.raises(ValueError, match='odd'):
        xm.convolve_same_centered(s, np.ones(4))


@pytest.mark.process
def test_fit_is_identical_under_other_cpu_dispatch():
    """The model text does not depend on NumPy's SIMD dispatch nor on the BLAS kernel (both pick CPU-specific code:
    before exactmath, np.convolve through OpenBLAS's Prescott kernel changed the weights' last digits)."""
    ref = subprocess.run([sys.executable, '-c', _FIT], capture_output=True, text=True, check=True,
                         timeout=300).stdout.strip()
    env = dict(os.environ, OPENBLAS_CORETYPE='Prescott', NPY_DISABLE_CPU_FEATURES='X86_V3')
    other = subprocess.run([sys.executable, '-c', _FIT], capture_output=True, text=True, check=True, env=env,
                           timeout=300).stdout.strip()
    assert len(ref) == 64 and other == ref
