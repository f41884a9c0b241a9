"""Developer tools of duavnet (``python -m duavnet.tools.imports``)."""
