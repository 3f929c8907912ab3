"""Errors the CLI turns into a one-line message and a non-zero exit."""


class PipelineError(Exception):
    """A user-facing failure: bad input, bad config, a missing artifact."""


class ArtifactError(PipelineError):
    """An artifact is missing, malformed, or has the wrong schema."""


class ConfigError(PipelineError):
    """The composed configuration is inconsistent."""
