"""The robustness tests reuse the integration tests' helpers (Monitor, overrides, run_plant...)."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / 'integration'))
