"""What the server checks of a message beyond its fields: its times against the server's
clock, its block, its rods against the block's outline.  One place, so the HTTP and the
MQTT ingest refuse the same messages for the same reasons.

A refused message is not stored; its reason is counted (``Store.count_rejection``) and
told to the sender (HTTP 422 with the reason; MQTT a ``rejected`` entry on the acks
topic), whose outbox keeps it as a dead letter.  Reasons:

* ``too_old`` / ``in_the_future``: a time more than ``IngestPolicy.max_age_s`` before or
  ``max_ahead_s`` after the server's clock (a terminal whose clock is wrong, or a replay);
* ``before_block``: an insertion that ends more than ``before_block_slack_s`` before its
  block was made (a block set out late in the day still takes that day's work);
* ``unknown_block``: no such block;
* ``outside_block``: a rod farther than ``outside_margin_m`` outside the block's outline
  (a wrong origin or a GNSS fault: counted in, it would put rods on no cell and rescale
  the maps).  With ``IngestPolicy.outside_block = "flag"`` such an insertion is stored
  instead, with its reason as its ``flag``, and kept out of coverage, KPIs and maps
  (listed beside them); either way an ``outside_block`` alarm tells the site.

Outlines are simple polygons (Shapely: valid, not self-intersecting, non-zero area).
"""

from __future__ import annotations

from dataclasses import dataclass

from vibrack.errors import VibrackError
from vibrack.server.messages import InsertionMessage, Telemetry, message_times_s


@dataclass(frozen=True)
class IngestPolicy:
    """The site's limits on what is stored (``vibrack serve`` options)."""

    #: oldest a message's time may be, seconds before the server's clock (a terminal
    #: offline for a week still delivers its outbox)
    max_age_s: float = 7 * 24 * 3600.0
    #: latest it may be, seconds after the server's clock (clock skew)
    max_ahead_s: float = 300.0
    #: how far outside the block's outline a rod may be (m): GNSS noise and the rods'
    #: radius at the edge of the block
    outside_margin_m: float = 2.0
    #: how long before a block's creation its insertions may have ended (s)
    before_block_slack_s: float = 24 * 3600.0
    #: an insertion outside the block: ``"reject"`` it, or ``"flag"``: store it flagged,
    #: out of coverage and maps (a site that wants every record kept)
    outside_block: str = "reject"

    def __post_init__(self):
        for name in ("max_age_s", "max_ahead_s", "outside_margin_m", "before_block_slack_s"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} = {getattr(self, name)}: give a value >= 0")
        if self.outside_block not in OUTSIDE_BLOCK_CHOICES:
            raise ValueError(
                f"outside_block = {self.outside_block!r}: give one of {OUTSIDE_BLOCK_CHOICES}"
            )


OUTSIDE_BLOCK_CHOICES = ("reject", "flag")


class Refused(VibrackError):
    """A message the server will not store; ``reason`` is counted and sent back."""


def block_outline(outline_xy_m) -> list[list[float]]:
    """The outline as a list of [x, y] (m), checked to be a simple polygon.

    Raises:
        VibrackError: ``invalid_input`` naming what is wrong (too few points, a point
            that is not two finite numbers, a ring that crosses itself, no area)."""
    from shapely.geometry import Polygon
    from shapely.validation import explain_validity

    try:
        ring = [[float(x), float(y)] for x, y in outline_xy_m]
    except (TypeError, ValueError):
        raise VibrackError(
            "invalid_input", "outline: give x,y pairs in metres, e.g. '0,0;40,0;40,20;0,20'"
        ) from None
    if len(ring) < 3:
        raise VibrackError("invalid_input", f"outline: {len(ring)} points; a block needs 3 or more")
    poly = Polygon(ring)
    if not all(abs(v) < 1e7 for p in ring for v in p):
        raise VibrackError("invalid_input", "outline: coordinates must be finite plan metres")
    if not poly.is_valid or poly.area <= 0:
        why = explain_validity(poly) if not poly.is_valid else "it has no area"
        raise VibrackError("invalid_input", f"outline is not a simple polygon: {why}")
    return ring


def check_message(
    msg: InsertionMessage | Telemetry, block: dict | None, now_s: float, policy: IngestPolicy
) -> str | None:
    """Raise :class:`Refused` if the server must not store ``msg``; ``block``: the row of
    an insertion's block (None: no such block).  Returns the flag to store an insertion
    with (``"outside_block: ..."``, the policy's ``"flag"`` mode), or None."""
    for t in message_times_s(msg):
        if t < now_s - policy.max_age_s:
            raise Refused(
                "too_old",
                f"time {t:.0f} s is {(now_s - t) / 86400:.1f} days before the server's clock "
                f"(at most {policy.max_age_s / 86400:.1f}): check the terminal's clock",
            )
        if t > now_s + policy.max_ahead_s:
            raise Refused(
                "in_the_future",
                f"time {t:.0f} s is {t - now_s:.0f} s after the server's clock "
                f"(at most {policy.max_ahead_s:.0f}): check the terminal's clock",
            )
    if not isinstance(msg, InsertionMessage):
        return None
    if block is None:
        raise Refused("unknown_block", f"block_id: no block {msg.block_id!r}")
    created = block.get("created_s")
    if created is not None and msg.end_s < created - policy.before_block_slack_s:
        raise Refused(
            "before_block",
            f"the insertion ended {(created - msg.end_s) / 3600:.1f} h before block "
            f"{msg.block_id!r} was made: check the terminal's clock and block",
        )
    from shapely.geometry import MultiPoint, Polygon

    outline = Polygon(block["outline_xy_m"])
    rods = MultiPoint([tuple(p) for p in msg.rods_xy_m])
    distance = max(outline.distance(p) for p in rods.geoms)
    if distance <= policy.outside_margin_m:
        return None
    why = (
        f"a rod {distance:.1f} m outside block {msg.block_id!r} "
        f"(at most {policy.outside_margin_m:.1f} m): check the machine's origin and GNSS"
    )
    if policy.outside_block == "flag":
        return f"outside_block: {why}"
    raise Refused("outside_block", why)


def outside_alarm(store, insertion: dict, detail: str, stored: bool) -> dict | None:
    """Raise the ``outside_block`` alarm of an insertion outside its block (a stored row
    or a message's fields: message_id, machine, block_id, end_s, rods_xy_m), refused or
    stored flagged; once per message id. Returns the alarm, or None (raised before)."""
    rods = insertion["rods_xy_m"]
    x, y = (sum(p[i] for p in rods) / len(rods) for i in (0, 1))
    what = "stored flagged, out of coverage" if stored else "refused"
    m = insertion["machine"]
    return store.add_alarm(
        f"outside_block:{insertion['message_id']}",
        insertion["block_id"],
        m,
        "outside_block",
        insertion["end_s"],
        f"{m}: insertion at ({x:.1f}, {y:.1f}) m {what}: {detail}",
        None,  # its place is off the block's map; the message says where
    )
