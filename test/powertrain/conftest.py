import shutil

import pytest
import yaml

from hev_powertrain.config import load_vehicle
from hev_powertrain.paths import config_path


@pytest.fixture(scope='session')
def vehicle():
    return load_vehicle()


@pytest.fixture(scope='session')
def vehicle_v1():
    """The bus before the Table III calibration: its maps as generated (engine.fuel_scale 1) and the hand-chosen
    driveline efficiency 0.92, the numbers the hand calculations below use."""
    return load_vehicle(config_path('vehicles/city_bus_18t_v1.yaml'))


@pytest.fixture
def cfg_copy(tmp_path):
    """A writable copy of config/vehicles/ -> (yaml path, loaded dict, save(dict) function)."""
    src = config_path('vehicles')
    dst = tmp_path / 'vehicles'
    shutil.copytree(src, dst)
    path = dst / 'city_bus_18t.yaml'
    data = yaml.safe_load(path.read_text())

    def save(d):
        path.write_text(yaml.safe_dump(d, sort_keys=False))
        return path
    return path, data, save
