"""Key expressions of a tracker's process-data link on the plant bus."""

from __future__ import annotations

from dataclasses import dataclass

from runtime.errors import ConfigError

_FORBIDDEN = set("*$?#") | {" "}


@dataclass(frozen=True, slots=True)
class PdoKeys:
    """The two keys of one EtherCAT-style link.

    ``pdo_in`` carries the slave's 88-byte input frames (slave -> master, "input" as seen by
    the master, as in EtherCAT); ``pdo_out`` carries the master's 28-byte requests.
    """

    pdo_in: str
    pdo_out: str

    def master(self) -> tuple[str, str]:
        """(tx, rx) for the master end."""
        return self.pdo_out, self.pdo_in

    def slave(self) -> tuple[str, str]:
        """(tx, rx) for the slave end."""
        return self.pdo_in, self.pdo_out


def _check_chunk(what: str, value: str) -> str:
    text = str(value).strip("/")
    if not text or _FORBIDDEN & set(text) or "//" in text:
        raise ConfigError(
            f"tracker {what} {value!r} cannot be used in a Zenoh key: use letters, digits, '-', '_' "
            "and '/' only, without wildcards"
        )
    return text


def tracker_pdo_keys(prefix: str, tracker_id: str | int) -> PdoKeys:
    """``{prefix}/tracker/{id}/pdo/in`` and ``.../pdo/out``; raises ConfigError on bad parts."""
    base = f"{_check_chunk('key prefix', prefix)}/tracker/{_check_chunk('id', str(tracker_id))}/pdo"
    return PdoKeys(pdo_in=f"{base}/in", pdo_out=f"{base}/out")
