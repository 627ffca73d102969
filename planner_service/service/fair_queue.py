"""Who gets the pool's places: one queue per client, served in turn, and who is refused when full.

A client may use every free place: on an idle service one client's burst is all planned. Only
when every place (workers + queue) is taken does anyone get ``busy``, and then the client holding
the most places loses first: a newcomer holding fewer takes the newest queued request of the
biggest holder, which is answered ``busy`` instead. So a flooding client cannot keep another out,
and the other's requests are dispatched in turn with the flood's, not after it.
"""

from __future__ import annotations

from collections import Counter, deque
from collections.abc import Iterable
from typing import Generic, Protocol, TypeVar


class HasClient(Protocol):
    client: str


J = TypeVar("J", bound=HasClient)


class FairQueue(Generic[J]):
    """Waiting jobs, one FIFO per client; ``peek`` / ``pop`` take from the clients in turn."""

    def __init__(self):
        self._queues: dict[str, deque[J]] = {}
        self._turn: deque[str] = deque()  # clients with waiting jobs, the next one first

    def __len__(self) -> int:
        return sum(len(q) for q in self._queues.values())

    def waiting(self, client: str) -> int:
        return len(self._queues.get(client, ()))

    def clients(self) -> list[str]:
        """The clients with waiting jobs."""
        return list(self._queues)

    def push(self, job: J) -> None:
        if job.client not in self._queues:
            self._queues[job.client] = deque()
            self._turn.append(job.client)
        self._queues[job.client].append(job)

    def peek(self) -> J | None:
        """The job ``pop`` would return."""
        return self._queues[self._turn[0]][0] if self._turn else None

    def pop(self) -> J:
        client = self._turn.popleft()
        job = self._queues[client].popleft()
        if self._queues[client]:
            self._turn.append(client)  # its next job waits for the others' turns
        else:
            del self._queues[client]
        return job

    def push_front(self, job: J) -> None:
        """Put back a job just popped (its worker could not take it): first again."""
        if job.client not in self._queues:
            self._queues[job.client] = deque()
        else:
            self._turn.remove(job.client)
        self._queues[job.client].appendleft(job)
        self._turn.appendleft(job.client)

    def pop_newest(self, client: str) -> J:
        """Take back the newest job of ``client`` (one refused to make room)."""
        job = self._queues[client].pop()
        if not self._queues[client]:
            del self._queues[client]
            self._turn.remove(client)
        return job

    def remove(self, job: J) -> bool:
        """Take ``job`` out of the queue (a cancel); False if it is not waiting."""
        queue = self._queues.get(job.client)
        if queue is None or job not in queue:
            return False
        queue.remove(job)
        if not queue:
            del self._queues[job.client]
            self._turn.remove(job.client)
        return True

    def drain(self) -> list[J]:
        jobs = [job for q in self._queues.values() for job in q]
        self._queues.clear()
        self._turn.clear()
        return jobs


def biggest_holder(running: Iterable[str], queue: FairQueue, newcomer: str) -> str:
    """When every place is taken: whom to refuse. Places held are running plus waiting jobs, the
    newcomer's counted with the one it asks for; only a client with a waiting job (or the
    newcomer) can give one back. A tie goes against the newcomer: it would only take a place from
    someone who holds as many."""
    held = Counter(running)
    for client in queue.clients():
        held[client] += queue.waiting(client)
    held[newcomer] += 1
    candidates = [c for c in held if c == newcomer or queue.waiting(c)]
    return max(candidates, key=lambda c: (held[c], c == newcomer))
