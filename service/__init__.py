"""lubmon's I/O half: HTTP service, storage, metrics and the command line."""

from importlib.metadata import PackageNotFoundError, version


def package_version() -> str:
    """The installed package's version: ``lubmon --version`` and the OpenAPI document's."""
    try:
        return version("lubmon")
    except PackageNotFoundError:  # a source tree that was never installed
        return "0+unknown"
