"""Example strategy plug-in for hev_ecms_controller (pip install -e examples/hev_thermostat; also a colcon package)."""
from setuptools import find_packages, setup

package_name = 'hev_thermostat'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='HEV AECMS maintainers',
    maintainer_email='maintainers@hev-aecms.invalid',
    description='Example strategy plug-in: a rule-based thermostat (charge-depleting / charge-sustaining) EMS.',
    license='Apache-2.0',
    entry_points={
        # the registration: the name 'thermostat' becomes a strategy everywhere (node parameter, hev-run, hev-sweep)
        'hev_ecms_controller.strategies': [
            'thermostat = hev_thermostat.thermostat:Thermostat',
        ],
    },
)
