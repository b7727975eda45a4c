"""olivia_client: a Python client for the oliviad REST API v1 (standard library only).

    from olivia_client import Client, OliviaError
    c = Client()                     # $OLIVIA_SERVER / $OLIVIA_TOKEN, else http://127.0.0.1:8080
    plan = c.plan("frame.png", goal=(4.0, 0.5), lidar="scan.pcd")
    print(plan.v, plan.omega)

See client/python/README.md.
"""
from .client import DEFAULT_SERVER, ENV_SERVER, ENV_TOKEN, Client, JobEvent, __version__, lidar_json, read_token_file
from .errors import OliviaError
from .transport import Response, RetryEvent, RetryPolicy, parse_retry_after
from .api_types import (Bank, BankHit, Caption, Embeddings, Goal, Health, Image, ImportLine, ImportResult, Job,
                    JobProgress, Model, Page, PlanResult, Pose, Ready, RetrieveResult, Token, Trajectory, Velocity,
                    WhoAmI)

__all__ = [
    "Client", "OliviaError", "RetryPolicy", "RetryEvent", "Response", "JobEvent", "parse_retry_after", "lidar_json",
    "read_token_file", "DEFAULT_SERVER", "ENV_SERVER", "ENV_TOKEN", "__version__",
    "Bank", "BankHit", "Caption", "Embeddings", "Goal", "Health", "Image", "ImportLine", "ImportResult", "Job",
    "JobProgress", "Model", "Page", "PlanResult", "Pose", "Ready", "RetrieveResult", "Token", "Trajectory",
    "Velocity", "WhoAmI",
]
