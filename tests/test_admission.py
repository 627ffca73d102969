"""Who gets the pool's places (the fair queue, in-process) and how often a map may be replaced."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from planner_service.protocol.errors import PlanningError
from planner_service.protocol.limits import MAX_UPLOADS_PER_SECOND
from planner_service.service.admission import ANONYMOUS, UploadRate, client_of
from planner_service.service.fair_queue import FairQueue, biggest_holder


@dataclass
class J:
    client: str
    n: int = 0


def test_clients_are_served_in_turn_each_in_its_own_order():
    q = FairQueue()
    for job in [J("a", 1), J("a", 2), J("a", 3), J("b", 1), J("c", 1), J("b", 2)]:
        q.push(job)
    order = []
    while len(q):
        assert q.peek() is not None
        order.append((q.peek().client, q.pop().n))
    assert order == [("a", 1), ("b", 1), ("c", 1), ("a", 2), ("b", 2), ("a", 3)]
    assert q.peek() is None


def test_a_job_put_back_is_first_again_and_the_newest_can_be_taken_back():
    q = FairQueue()
    for job in [J("a", 1), J("b", 1), J("a", 2)]:
        q.push(job)
    first = q.pop()
    q.push_front(first)
    assert q.pop() is first and q.waiting("a") == 1
    assert q.pop_newest("b").n == 1 and q.waiting("b") == 0 and q.clients() == ["a"]
    assert [j.n for j in q.drain()] == [2] and len(q) == 0


def test_when_full_the_biggest_holder_loses_and_a_tie_goes_against_the_newcomer():
    q = FairQueue()
    for job in [J("flood"), J("flood"), J("other")]:
        q.push(job)
    running = ["flood"]  # flood holds 3 places, other 1
    assert biggest_holder(running, q, "polite") == "flood"
    assert biggest_holder(running, q, "other") == "flood"
    assert biggest_holder(running, q, "flood") == "flood"  # the flood's next request is refused itself
    assert biggest_holder(["x", "y"], FairQueue(), "x") == "x"  # nothing queued to give back: the newcomer


@pytest.mark.parametrize("attachment, client", [
    (b"client=robot-7", "robot-7"), (None, ANONYMOUS), (b"", ANONYMOUS), (b"client=", ANONYMOUS),
    (b"client=" + b"x" * 65, ANONYMOUS), (b"client=a b", ANONYMOUS), (b"\xff\xfe", ANONYMOUS), (b"user=bob", ANONYMOUS),
])
def test_clients_are_named_by_their_attachment_or_share_the_anonymous_name(attachment, client):
    assert client_of(attachment) == client


def test_uploads_are_limited_per_map_in_any_one_second():
    rate = UploadRate()
    for i in range(MAX_UPLOADS_PER_SECOND):
        rate.count("m", now=10.0 + i * 0.1)
    with pytest.raises(PlanningError, match="uploaded 5 times in the last second"):
        rate.count("m", now=10.5)
    rate.count("other", now=10.5)
    rate.count("m", now=11.01)  # the first one has left the window
