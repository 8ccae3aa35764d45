"""Where this package's defaults live, and the defaults of the shipped model (no rclpy)."""
from __future__ import annotations

from pathlib import Path

from hev_powertrain.paths import config_path

MODEL_FILE = 'style_model.json'
PARAMS_FILE = 'style_recognizer.yaml'

#: Features of the shipped model: the paper's throttle and acceleration (Sec. III) plus ``log_pedal_rate`` (our
#: extension, see :mod:`.tracker`): held-out accuracy 97.6 / 86.6 % (moderate / aggressive seconds) with it,
#: 97.3 / 82.4 % with throttle,accel alone, short of the 85 % aggressive we aim for.
DEFAULT_FEATURES = ('throttle', 'accel', 'log_pedal_rate')


def default_model_path(config_dir=None) -> Path:
    """config/style_model.json (``hev_powertrain.paths.config_path``; ``config_dir``: an explicit config root)."""
    return Path(config_path(MODEL_FILE, config_dir))
