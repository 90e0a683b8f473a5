"""The service against its own OpenAPI schema (schemathesis, loopback only): a few hundred
generated requests — examples, boundary values, fuzzed bodies, and linked calls on created
sessions — and no response is a 500 or differs from the schema."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

CHECKS = (
    "not_a_server_error,status_code_conformance,content_type_conformance,"
    "response_schema_conformance,response_headers_conformance"
)


@pytest.mark.slow
def test_no_server_errors_and_every_response_matches_the_schema(launch, tmp_path):
    st = shutil.which("st", path=str(Path(sys.executable).parent))
    if st is None:  # pragma: no cover - schemathesis is a test dependency
        pytest.skip("schemathesis is not installed")
    srv = launch(tmp_path / "s.db")
    out = subprocess.run(
        [
            st, "run", f"{srv.url}/openapi.json", "--checks", CHECKS, "--max-examples", "30",
            "--workers", "1", "--generation-deterministic", "--max-time", "120",
        ],
        cwd=tmp_path, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    summary = out.stdout[-3000:]
    assert out.returncode == 0, summary
    assert " passed" in summary and "failed" not in summary.lower().replace("0 failed", "")
    assert not any("Traceback" in line for line in srv.stderr), "".join(srv.stderr)[-3000:]
