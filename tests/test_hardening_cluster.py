"""Cluster security: the campaign's Dask LocalCluster refuses a client without its keys.

The LocalCluster of ``--executor dask`` speaks TLS with a certificate authority made for it
(in memory), so a process on the same machine that finds the scheduler's port can neither
connect nor submit code; its HTTP servers serve nothing. A remote ``--address`` needs TLS
credentials or an explicit ``--insecure``.
"""

from __future__ import annotations

import gc
import subprocess
import sys
import urllib.error
import urllib.request
import warnings

import pytest

distributed = pytest.importorskip("distributed")
pytest.importorskip("cryptography")

import dask  # noqa: E402

from twin.cli import main  # noqa: E402
from twin.studies.campaign.executors import _NO_HTTP_ROUTES, DaskExecutor  # noqa: E402

# The refused clients' sockets are closed by distributed when they are collected, which
# pytest reports as an "unraisable" ResourceWarning in whichever test runs next: not a
# behaviour of twin, and the refusal itself is asserted.
pytestmark = pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning",
                                        "ignore::ResourceWarning")

#: How long an uninvited client may try to connect. [s] Long enough for a TLS handshake on a
#: loaded machine; the refusal itself is immediate.
CONNECT_TIMEOUT = "5s"


def _double(x: int) -> int:
    return 2 * x


@pytest.fixture(scope="module")
def cluster():
    with dask.config.set(_NO_HTTP_ROUTES), DaskExecutor(workers=1).local_cluster() as c:
        yield c
    # collect what the refused and closed clients left, here rather than in the next module's
    # first test (CI once failed there on a socket of this module's); a fixture's teardown
    # is outside the marks above, hence the explicit filter
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ResourceWarning)
        gc.collect()


def test_the_local_cluster_listens_on_loopback_with_tls(cluster):
    address = cluster.scheduler_address
    assert address.startswith("tls://127.0.0.1:")


#: The uninvited client, run as a separate process (as an intruder would be): it prints
#: "refused <exception>" or "connected". Out of process, its half-made Client (the refusal
#: leaves its I/O loop thread and sockets to the garbage collector) cannot touch this
#: process's clients; in process it once hung the next test.
_INTRUDER = """
import sys, distributed
try:
    client = distributed.Client(sys.argv[1], timeout=sys.argv[2])
except (OSError, TypeError, ValueError) as e:
    print("refused", type(e).__name__)
else:
    client.close()
    print("connected")
"""


def test_a_client_without_the_certificates_is_refused(cluster):
    port = cluster.scheduler_address.rsplit(":", 1)[1]
    for address in (cluster.scheduler_address, f"tcp://127.0.0.1:{port}"):
        done = subprocess.run([sys.executable, "-c", _INTRUDER, address, CONNECT_TIMEOUT],
                              capture_output=True, text=True, timeout=120,
                              stdin=subprocess.DEVNULL)
        assert done.stdout.startswith("refused "), (address, done.stdout, done.stderr[-2000:])


def test_the_holder_of_the_certificates_runs_code(cluster):
    # positive control: the refusal above is the credentials, not a dead cluster
    with distributed.Client(cluster, security=cluster.security) as client:
        assert client.submit(_double, 21).result(timeout=60) == 42


def test_no_dashboard_or_info_page_is_served(cluster):
    http = cluster.scheduler.services["dashboard"]  # distributed's name for its HTTP server
    assert http.port != 8787
    for route in ("/status", "/info/main/workers.html", "/json/counts.json", "/health"):
        with pytest.raises(urllib.error.HTTPError) as e:
            urllib.request.urlopen(f"http://127.0.0.1:{http.port}{route}", timeout=10).close()
        e.value.close()  # an HTTPError holds the response's socket open until it is collected
        assert e.value.code == 404, route


def test_a_remote_address_needs_tls_or_insecure(tmp_path, capsys):
    code = main(["campaign", "--config", "tiny", "--out", str(tmp_path / "o"), "--executor",
                 "dask", "--address", "tcp://127.0.0.1:1", "--quiet", "--no-plots"])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "--address must come with TLS credentials" in err[0]
    assert "--insecure" in err[0]
