"""
Build every phase controller from one flat, dotted parameter mapping (a ros__parameters tree).

The same mapping comes from config/controllers/*.yaml in a batch run and from the declared ROS
parameters in the controller node, so both validate through the same tables.
"""

from dataclasses import dataclass
import pathlib
from typing import Any, Dict, Iterable, List, Mapping, Sequence, Union

from fes_common.config import config_path
from fes_common.parameter_files import node_parameters
from fes_control.controllers.bilateral import BilateralController
from fes_control.controllers.channels import ChannelMap, CURRENT_SPECS, DEFAULT_CHANNEL_MUSCLES
from fes_control.controllers.onoff import ONOFF_SPECS, OnOffSitDown
from fes_control.controllers.onzoff import ONZOFF_SPECS, OnZoffSitDown
from fes_control.controllers.open_loop import Hold, OPEN_LOOP_SIT_DOWN_SPECS, RampToZero
from fes_control.controllers.open_loop import STAND_UP_SPECS, StandUpRamp
from fes_control.controllers.params import check_value, ControllerConfigError, LEGS, ParamSpec
from fes_control.controllers.params import validate_group
from fes_control.controllers.phases import BUCKLE1, FAULT, SITTING, STANDING, STANDING_UP
from fes_control.controllers.sit_down import OpenLoopSitDown, SIT_DOWN_SPECS, SitDownLaw
from fes_control.controllers.standing import KEC_SPECS, KneeExtensionController, KneePid
from fes_control.controllers.standing import PID_SPECS

# Per-leg parameter groups: ``<group>.<leg>.<name>``.
GROUPS: Dict[str, Sequence[ParamSpec]] = {
    'stimulation': CURRENT_SPECS,
    'stand_up': STAND_UP_SPECS,
    'pid': PID_SPECS,
    'kec': KEC_SPECS,
    'sit_down': SIT_DOWN_SPECS,
    'open_loop': OPEN_LOOP_SIT_DOWN_SPECS,
    'onoff': ONOFF_SPECS,
    'onzoff': ONZOFF_SPECS,
}
SCALAR_SPECS = (
    ParamSpec('fallback_ramp_down_s', 1.5, 0.1, 10.0,
              'sensor fault while sitting down: time of the open-loop ramp of every channel to '
              'zero, s (chosen)'),
)
STANDING_STRATEGIES = ('pid', 'kec')
SIT_DOWN_STRATEGIES = ('open_loop', 'onoff', 'onzoff')


@dataclass
class ControllerConfig:
    """Validated controller parameters: ``groups[group][leg][name]`` plus the choices."""

    groups: Dict[str, Dict[str, Dict[str, float]]]
    channel_muscles: List[str]
    standing_strategy: str
    sit_down_strategy: str
    fallback_ramp_down_s: float


def choice(values: Mapping[str, object], name: str, default: str,
           options: Sequence[str]) -> str:
    """Return the string parameter ``name`` if it is one of ``options``."""
    value = values.get(name, default)
    if value not in options:
        raise ControllerConfigError(name, f'{value!r} is not one of {list(options)}')
    return str(value)


def load_config(values: Mapping[str, Any]) -> ControllerConfig:
    """Validate a flat dotted mapping; missing parameters take the defaults of the tables."""
    groups = {name: validate_group(name, specs, values) for name, specs in GROUPS.items()}
    scalars = {spec.name: check_value(spec.name, values.get(spec.name, spec.default), spec)
               for spec in SCALAR_SPECS}
    muscles = list(values.get('channel_muscles', DEFAULT_CHANNEL_MUSCLES))
    return ControllerConfig(
        groups=groups, channel_muscles=muscles,
        standing_strategy=choice(values, 'standing_strategy', 'pid', STANDING_STRATEGIES),
        sit_down_strategy=choice(values, 'sit_down_strategy', 'onzoff', SIT_DOWN_STRATEGIES),
        fallback_ramp_down_s=scalars['fallback_ramp_down_s'])


def default_parameter_file(name: str = 'controllers.yaml') -> pathlib.Path:
    """Return an installed parameter file of fes_control (config/controllers/<name>)."""
    return config_path('fes_control', 'controllers', name)


def read_parameter_files(paths: Iterable[Union[str, pathlib.Path]],
                         node_name: str = 'controller') -> Dict[str, object]:
    """Merge what ``node_name`` gets from each ros__parameters YAML file, flattened, in order."""
    merged: Dict[str, object] = {}
    for path in paths:
        merged.update(node_parameters(pathlib.Path(path).read_text(), node_name))
    return merged


class SitDownController(BilateralController):
    """A sitting-down strategy; its phase is the stage of the leg furthest behind."""

    laws: Mapping[str, SitDownLaw]

    @property
    def phase(self) -> int:
        """Return BUCKLE1, BUCKLE2 or SIT_DOWN: the least advanced leg's stage."""
        return min(law.stage for law in self.laws.values())


def make_stand_up(cfg: ControllerConfig, channel_map: ChannelMap) -> BilateralController:
    """Return the open-loop standing-up ramp."""
    laws = {leg: StandUpRamp(cfg.groups['stand_up'][leg], leg) for leg in LEGS}
    return BilateralController('stand_up_ramp', STANDING_UP, laws, channel_map)


def make_standing(cfg: ControllerConfig, channel_map: ChannelMap) -> BilateralController:
    """Return the standing controller of ``cfg.standing_strategy`` (PID or KEC)."""
    law = KneePid if cfg.standing_strategy == 'pid' else KneeExtensionController
    laws = {leg: law(cfg.groups[cfg.standing_strategy][leg], leg) for leg in LEGS}
    return BilateralController(cfg.standing_strategy, STANDING, laws, channel_map)


def make_sit_down(cfg: ControllerConfig, channel_map: ChannelMap,
                  strategy: str = '') -> SitDownController:
    """Return the sitting-down controller of ``strategy`` (default: ``cfg.sit_down_strategy``)."""
    strategy = strategy or cfg.sit_down_strategy
    law = {'open_loop': OpenLoopSitDown, 'onoff': OnOffSitDown,
           'onzoff': OnZoffSitDown}[strategy]
    laws = {leg: law(cfg.groups['sit_down'][leg], cfg.groups[strategy][leg], leg)
            for leg in LEGS}
    return SitDownController(strategy, BUCKLE1, laws, channel_map)


def make_fault_hold(channel_map: ChannelMap) -> BilateralController:
    """Return the open-loop hold of the standing pattern (sensor fault while standing)."""
    return BilateralController('fault_hold', FAULT, {leg: Hold() for leg in LEGS}, channel_map)


def make_fault_ramp_down(cfg: ControllerConfig, channel_map: ChannelMap) -> BilateralController:
    """Return the open-loop ramp-down (sensor fault while sitting down)."""
    laws = {leg: RampToZero(cfg.fallback_ramp_down_s) for leg in LEGS}
    return BilateralController('fault_ramp_down', FAULT, laws, channel_map)


def make_idle(channel_map: ChannelMap) -> BilateralController:
    """Return the zero output of SITTING, ESTOP and a stimulator fault."""
    return BilateralController('idle', SITTING, {leg: RampToZero(0.0) for leg in LEGS},
                               channel_map)


def make_channel_map(cfg: ControllerConfig) -> ChannelMap:
    """Return the channel map with the per-leg currents of ``cfg``."""
    currents = {f'stimulation.{leg}.{name}': value
                for leg, table in cfg.groups['stimulation'].items()
                for name, value in table.items()}
    return ChannelMap(cfg.channel_muscles, currents)
