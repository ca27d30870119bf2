"""The session's instruments: the drivers built from the session config, with "twin"
addresses replaced by the twins' ports and resource."""

from __future__ import annotations

from dataclasses import dataclass

from drivers.encoder import EncoderBoard
from drivers.ild1700.sensor import ILD1700
from drivers.interfaces import AngleSource, DisplacementSource, WaveformGenerator
from drivers.wavetek75 import Wavetek75, Wavetek75Config
from rig.session.config import TWIN, SessionConfig
from sim_devices.config import TwinsConfig


@dataclass(frozen=True)
class TwinAddresses:
    encoder_port: str
    laser_port: str
    generator_resource: str


def with_twin_addresses(
    config: SessionConfig, twins: TwinAddresses, twins_config: TwinsConfig
) -> SessionConfig:
    """The config with every "twin" port or resource replaced by the twins' one. A twin's
    calibration is known exactly, so it is used too: the encoder's zero and protocol, the
    laser's measuring range, and where it sees the support at rest."""
    encoder, laser, generator = config.encoder_config, config.laser_config, config.generator_config
    update: dict[str, object] = {}
    if encoder.port == TWIN:
        board = twins_config.encoder
        update["encoder"] = encoder.model_copy(
            update={
                "port": twins.encoder_port,
                "protocol": board.protocol,
                "zero_count_12bit": float(board.magnet_zero_counts),
                "direction": board.direction,
            }
        )
    if laser.port == TWIN:
        sensor = twins_config.laser
        update["laser"] = laser.model_copy(
            update={"port": twins.laser_port, "measuring_range_mm": sensor.measuring_range_mm}
        )
        if config.laser_mount.zero_mm is None:
            update["laser_mount"] = config.laser_mount.model_copy(
                update={
                    "zero_mm": sensor.rest_distance_mm - sensor.start_of_range_mm,
                    "direction": sensor.direction,
                }
            )
    if generator.resource == TWIN:
        update["generator"] = generator.model_copy(update={"resource": twins.generator_resource})
    return config.model_copy(update=update)


@dataclass
class Instruments:
    encoder: AngleSource
    laser: DisplacementSource
    generator: WaveformGenerator


def make_instruments(config: SessionConfig) -> Instruments:
    """Driver objects (not yet opened) for a config whose addresses are all real."""
    encoder, laser = config.encoder_config, config.laser_config
    for name, address in (
        ("encoder.port", encoder.port),
        ("laser.port", laser.port),
        ("generator.resource", config.generator_config.resource),
    ):
        if address == TWIN:
            raise ValueError(f"{name} is 'twin' but no twins were started")
    return Instruments(
        encoder=EncoderBoard(encoder),
        laser=ILD1700(laser),
        generator=make_generator(config.generator_config),
    )


def make_generator(config: Wavetek75Config) -> WaveformGenerator:
    return Wavetek75(config)
