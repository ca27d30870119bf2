"""The encoder board: decoders of both protocols (pure: bytes in, arrays out) and the driver."""

from drivers.encoder.angle import AngleUnwrapper
from drivers.encoder.board import EncoderBoard, make_decoder
from drivers.encoder.config import EncoderConfig, load_encoder_config
from drivers.encoder.legacy import LegacyLineDecoder, millis_skip_test, sketch_line
from drivers.encoder.rigenc import RigEncDecoder, encode_frame
from drivers.encoder.samples import EncoderSamples

__all__ = [
    "AngleUnwrapper",
    "EncoderBoard",
    "EncoderConfig",
    "EncoderSamples",
    "LegacyLineDecoder",
    "RigEncDecoder",
    "encode_frame",
    "load_encoder_config",
    "make_decoder",
    "millis_skip_test",
    "sketch_line",
]
