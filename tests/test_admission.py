"""The admission rules on their own: shares per client, the anonymous bucket, the upload rate."""

from __future__ import annotations

import pytest

from planner_service.protocol.errors import PlanningError
from planner_service.protocol.limits import MAX_UPLOADS_PER_SECOND
from planner_service.service.admission import ANONYMOUS, Admission, client_of


def test_a_client_holds_at_most_half_the_places_and_gets_them_back():
    admission = Admission(places=6)
    for _ in range(3):
        admission.enter("a")
    with pytest.raises(PlanningError, match="3 requests in flight"):
        admission.enter("a")
    admission.enter("b")  # another client is not held back
    admission.leave("a")
    admission.enter("a")


def test_a_tiny_pool_still_admits_one_request_a_client():
    admission = Admission(places=1)
    admission.enter("a")
    with pytest.raises(PlanningError):
        admission.enter("a")


@pytest.mark.parametrize("attachment, client", [
    (b"client=robot-7", "robot-7"), (None, ANONYMOUS), (b"", ANONYMOUS), (b"client=", ANONYMOUS),
    (b"client=" + b"x" * 65, ANONYMOUS), (b"client=a b", ANONYMOUS), (b"\xff\xfe", ANONYMOUS), (b"user=bob", ANONYMOUS),
])
def test_clients_are_named_by_their_attachment_or_share_the_anonymous_bucket(attachment, client):
    assert client_of(attachment) == client


def test_uploads_are_limited_per_map_in_any_one_second():
    admission = Admission(places=4)
    for i in range(MAX_UPLOADS_PER_SECOND):
        admission.upload("m", now=10.0 + i * 0.1)
    with pytest.raises(PlanningError, match="uploaded 5 times in the last second"):
        admission.upload("m", now=10.5)
    admission.upload("other", now=10.5)
    admission.upload("m", now=11.01)  # the first one has left the window
