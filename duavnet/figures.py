"""Report figures: moved to :mod:`duavnet.report.figures`; this name stays importable."""

from duavnet.report.figures import *  # noqa: F403
