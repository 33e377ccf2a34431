import pytest

from nanopos_cli.specs import load_profile


@pytest.fixture(scope="session")
def paper():
    return load_profile("paper").model


@pytest.fixture(scope="session")
def paper_macro():
    return load_profile("paper-macro").model
