"""Acquisition backends. Each backend module imports its SDK lazily, so only the one in use is needed."""

from .base import (
    SOURCE_TYPES,
    ChannelInfo,
    SampleBlock,
    Source,
    SourceSpec,
    Subscription,
    acquire_source,
    open_sources,
    register_source_type,
    release_source,
    source_class,
)

__all__ = [
    "SOURCE_TYPES",
    "ChannelInfo",
    "SampleBlock",
    "Source",
    "SourceSpec",
    "Subscription",
    "acquire_source",
    "open_sources",
    "register_source_type",
    "release_source",
    "source_class",
]
