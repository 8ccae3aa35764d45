"""Example strategy plug-in for hev_ecms_controller: a rule-based thermostat (see thermostat.py)."""
from .thermostat import Thermostat

__all__ = ['Thermostat']
