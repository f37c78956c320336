"""Cache policy: a stage's result is reused when its inputs' *content*, its
parameters, the model files and the code are the same, across runs.

Prefect's default policy includes the flow run id and so never hits across runs.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from prefect.cache_policies import CachePolicy

from apfd.fingerprint import code_version, fingerprint


@dataclass
class ContentCache(CachePolicy):
    """Key = sha256(stage, code version, model sha256s, content of every input)."""

    stage: str = ""
    ignore: tuple[str, ...] = ()  # inputs that only label the run (e.g. video_id) and do not change the result

    def compute_key(self, task_ctx: Any, inputs: dict[str, Any], flow_parameters: dict[str, Any],
                    **kwargs: Any) -> str | None:
        from apfd.models import model_sha256s

        relevant = {k: v for k, v in inputs.items() if k not in self.ignore}
        extra = []
        if self.stage == "transcribe":  # its model is pinned apart from the hand models
            from apfd.transcribe.model import available, verify

            extra = [{"transcription_model": verify() if available() else None}]
        return f"{self.stage}-" + fingerprint(self.stage, code_version(), model_sha256s(), relevant, *extra)


def retry_on_io(task: Any, task_run: Any, state: Any) -> bool:
    """Retry only transient I/O failures, never bad input or bugs."""
    from apfd.errors import ApfdError

    try:
        state.result(raise_on_failure=True)
    except ApfdError:
        return False
    except (OSError, TimeoutError):
        return True
    except Exception:
        return False
    return False
