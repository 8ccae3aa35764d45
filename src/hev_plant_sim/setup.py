"""ament_python package hev_plant_sim (also pip-installable, editable, into the project's venv)."""
import os
from glob import glob

from setuptools import find_packages, setup

package_name = 'hev_plant_sim'
# The project keeps one config/ tree at the repository root (one source of truth); each package installs
# the part of it that it owns into share/<package>/config so that an installed package finds its defaults.
CONFIG_ITEMS = ['cycles', 'drivers.yaml', 'plant_sim.yaml']


def _config_data_files():
    """data_files entries (share dir, [files]) for this package's part of ../../config."""
    out = {}
    for item in CONFIG_ITEMS:
        path = os.path.join('..', '..', 'config', item)
        files = [path] if os.path.isfile(path) else glob(os.path.join(path, '**', '*'), recursive=True)
        for f in files:
            if os.path.isfile(f):
                rel = os.path.relpath(os.path.dirname(f), os.path.join('..', '..', 'config'))
                dest = os.path.normpath(os.path.join('share', package_name, 'config', rel))
                out.setdefault(dest, []).append(f)
    return sorted(out.items())


setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        *[(d, sorted(glob(os.path.join('launch', '*')))) for d in ['share/' + package_name + '/launch']
          if glob(os.path.join('launch', '*'))],
        *_config_data_files(),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='HEV AECMS maintainers',
    maintainer_email='maintainers@hev-aecms.invalid',
    description='Plant simulation node: the hybrid city bus, its driver model and the drive cycles.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'plant_sim = hev_plant_sim.node:main',
            'hev-cycle = hev_plant_sim.cycle_tool:main',
        ],
    },
)
