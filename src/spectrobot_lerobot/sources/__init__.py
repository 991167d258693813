"""Acquisition backends. Each backend module declares its config (importable without its SDK) and its
Source, whose SDK is imported only when a camera connects. Importing this package registers the
built-in source types."""

from . import opendaq, simulated, soundcard, teensy  # noqa: F401  (registers the source configs)
from .base import (
    DEFAULT_SAMPLE_RATE,
    ChannelInfo,
    SampleBlock,
    Source,
    SourceConfig,
    SourceSpec,
    Subscription,
    acquire_source,
    open_sources,
    release_source,
    source_types,
)
from .opendaq import OpenDAQSourceConfig
from .simulated import SimulatedSourceConfig
from .soundcard import SoundcardSourceConfig
from .teensy import TeensySourceConfig

__all__ = [
    "DEFAULT_SAMPLE_RATE",
    "ChannelInfo",
    "OpenDAQSourceConfig",
    "SampleBlock",
    "SimulatedSourceConfig",
    "Source",
    "SourceConfig",
    "SoundcardSourceConfig",
    "SourceSpec",
    "Subscription",
    "TeensySourceConfig",
    "acquire_source",
    "open_sources",
    "release_source",
    "source_types",
]
