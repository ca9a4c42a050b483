"""Every peer test runs on both systems unless it says otherwise."""
import pytest


@pytest.fixture(params=["cartpole", "quadrotor"])
def system_name(request):
    return request.param
