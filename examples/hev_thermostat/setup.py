"""Example strategy plug-in for hev_ecms_controller (pip install -e examples/hev_thermostat; also a colcon package):
metadata, data files and the entry point that registers the strategy are declared in setup.cfg."""
from setuptools import setup

setup()
