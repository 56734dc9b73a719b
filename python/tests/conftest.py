import warnings

import pytest

# Gymnasium warns that every -v4 id is out of date; the tests mean to run them.
warnings.filterwarnings("ignore", message=".*is out of date.*")
warnings.filterwarnings("ignore", message=".*Box observation space (minimum|maximum) value is.*infinity.*")


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*is out of date.*")
        warnings.filterwarnings("ignore", message=".*infinity.*")
        yield
