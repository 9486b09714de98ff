"""Drive a whole study through the app's HTTP API, as an experimenter and participants would.

The runner logs in like the dashboard, enrols participants, runs each session step by step
(start -> for each task: wait for the robot at its place, start the task with a simulated
person walking the aisle -> questionnaire answered on the participant API -> interview note ->
next session -> final interview), and excludes a participant whose robot could not show the
condition because of a sensor fault, as the paper did with 2 of its 25; the next participant
enrolled then takes the freed order. It talks HTTP only: what works here works from the pages.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import httpx
import numpy as np

from study_app.rehearsal.behaviour import (
    SPOILING_FAULT,
    draw_demographics,
    draw_habits,
    faulty_participants,
)
from study_app.rehearsal.response_model import ResponseModel, SimulatedRespondent

# Short interview answers in the spirit of the paper's (Sec. 6.3), by what the robot did.
# What the paper's participants said of its four robots (Sec. 6.3), by condition label; the
# conditions of other designs get the plain answers.
_DESCRIPTIONS = {
    "rotation=on,slide=on": (
        "It was kind.",
        "It was welcoming the customer.",
        "It was watching me.",
    ),
    "rotation=on,slide=off": (
        "It behaved like a human.",
        "It was monitoring.",
        "It did not disturb me.",
    ),
    "rotation=off,slide=on": ("It was rushing.", "It avoided me.", "It did not look at me."),
    "rotation=off,slide=off": (
        "It avoided me and stopped.",
        "An obstacle.",
        "It let me pick up the goods.",
    ),
}
_PLAIN_DESCRIPTIONS = ("It let me pass.", "A robot in the aisle.", "It kept to its side.")
_FINAL_INTERVIEW = (
    "Preferred the robots that turned towards me; the one that kept moving seemed in a hurry."
)


class RehearsalError(RuntimeError):
    """The app answered something a rehearsal cannot go on from."""


@dataclass(frozen=True)
class RehearsalConfig:
    """What to rehearse."""

    participants: int = 24  # to complete (excluded ones are replaced)
    seed: int = 1
    sensor_fault_rate: float = 0.0  # share of participants whose sensors fail in one task
    same_side_probability: float = 0.1
    response_model: ResponseModel = field(default_factory=ResponseModel.from_eta_p2)
    seconds_per_item: float = 3.0  # simulated reading time, reported as elapsed_ms
    max_enrolments: int | None = None  # stop enrolling after this many (default: 2x target)
    step_timeout_s: float = 120.0


@dataclass
class RehearsalOutcome:
    completed: list[str] = field(default_factory=list)
    excluded: list[tuple[str, str]] = field(default_factory=list)
    tasks_run: int = 0
    tasks_flagged: int = 0


@dataclass(frozen=True)
class FaultPlan:
    """Which one task of a participant's (if any) gets the spoiling sensor fault."""

    session: int | None
    task: int

    def faults_for(self, position: int, number: int) -> dict[str, Any] | None:
        hit = position == self.session and number == self.task
        return dict(SPOILING_FAULT) if hit else None


class StudyApi:
    """The app's JSON API as the dashboard's scripts call it (cookie session + CSRF header)."""

    def __init__(self, client: httpx.Client) -> None:
        self._client = client
        self._csrf = ""

    def login(self, *, username: str, password: str) -> None:
        body = self._call("POST", "/api/auth/login", {"username": username, "password": password})
        self._csrf = str(body["csrf_token"])

    def get(self, path: str, **params: Any) -> Any:
        return self._call("GET", path, None, params=params)

    def post(self, path: str, payload: Mapping[str, Any] | None = None) -> Any:
        return self._call("POST", path, dict(payload or {}))

    def _call(
        self,
        method: str,
        path: str,
        payload: dict[str, Any] | None,
        params: Mapping[str, Any] | None = None,
    ) -> Any:
        headers = {"X-CSRF-Token": self._csrf} if self._csrf else {}
        response = self._client.request(method, path, json=payload, params=params, headers=headers)
        if response.status_code >= 400:
            try:
                detail = response.json().get("detail", response.text)
            except ValueError:
                detail = response.text
            raise RehearsalError(f"{method} {path} -> {response.status_code}: {detail}")
        return response.json() if response.content else None


def _respond(
    api: StudyApi,
    *,
    state: Mapping[str, Any],
    respondent: SimulatedRespondent,
    items: Sequence[tuple[str, str, bool]],
    rng: np.random.Generator,
    seconds_per_item: float,
) -> None:
    questionnaire = state.get("questionnaire")
    if not questionnaire:
        raise RehearsalError(f"session {state['id']} has no questionnaire link")
    token = str(questionnaire["url"]).rstrip("/").rsplit("/", 1)[-1].split("?", 1)[0]
    levels = state.get("condition_levels") or {}
    if not levels:
        raise RehearsalError("the rehearsal needs the condition levels (turn blind mode off)")
    answers = respondent.answer(condition=levels, items=items)
    elapsed_ms = 0
    for item_id in rng.permutation(list(answers)):
        elapsed_ms += int(1000 * seconds_per_item * rng.uniform(0.6, 1.4))
        api.post(
            f"/api/q/{token}/answers",
            {"item_id": str(item_id), "value": answers[str(item_id)], "elapsed_ms": elapsed_ms},
        )
    api.post(f"/api/q/{token}/submit", {})


def _sensor_fault_of(state: Mapping[str, Any]) -> str | None:
    """Why a session's sensing failed (the paper's reason to exclude), if it did."""
    for task in state.get("tasks", []):
        if task.get("sensing_ok") is False:
            return f"task {task['number']}: {task.get('flag_reason') or 'sensing failed'}"
    return None


def _count_flagged(state: Mapping[str, Any]) -> int:
    return sum(1 for task in state.get("tasks", []) if task.get("flagged"))


def _run_session(
    api: StudyApi,
    *,
    session_id: int,
    pedestrian_for_task: Callable[[], dict[str, Any]],
    faults_for_task: Callable[[int], dict[str, Any] | None],
    seed: int,
    timeout_s: float,
    outcome: RehearsalOutcome,
) -> dict[str, Any]:
    """Run a session up to its questionnaire; returns the state (or the flagged state)."""
    state = api.post(f"/api/sessions/{session_id}/start")
    while True:
        next_step = state["next"]
        if state["status"] == "questionnaire":
            return dict(state)
        if next_step["action"] == "start_task" and next_step["waiting"] is None:
            number = int(next_step["task_number"])
            state = api.post(
                f"/api/sessions/{session_id}/tasks/{number}/start",
                {
                    "pedestrian": pedestrian_for_task(),
                    "faults": faults_for_task(number),
                    "seed": seed * 100 + number,
                },
            )
            outcome.tasks_run += 1
            state = api.get(
                f"/api/sessions/{session_id}/wait",
                action=["start_task", "retry_task", "questionnaire", "aborted"],
                timeout_s=timeout_s,
            )
            if _sensor_fault_of(state) is not None:
                return dict(state)
            continue
        if next_step["action"] == "retry_task":
            return dict(state)
        if state["status"] == "aborted":
            return dict(state)
        # The robot is on its way (or the link is busy): wait for the next thing to do.
        state = api.get(
            f"/api/sessions/{session_id}/wait",
            action=["start_task", "retry_task", "questionnaire", "aborted"],
            timeout_s=timeout_s,
        )


def rehearse(
    api: StudyApi,
    *,
    config: RehearsalConfig,
    items: Sequence[tuple[str, str, bool]],
    scale_points: int,
    on_session_done: Callable[[str, int], None] | None = None,
) -> RehearsalOutcome:
    """Run the rehearsal described by ``config`` through ``api`` (already logged in).

    ``items`` are the questionnaire's (item_id, measure, reverse_keyed); ``on_session_done``
    is told (participant code, session position) after every session, for a progress bar.
    """
    if config.participants < 1:
        raise ValueError(f"a rehearsal needs at least 1 participant, got {config.participants}")
    rng = np.random.default_rng(config.seed)
    max_enrolments = config.max_enrolments or 2 * config.participants + 2
    faulty = faulty_participants(
        rng, n_participants=max_enrolments, fault_rate=config.sensor_fault_rate
    )
    existing = {p["code"] for p in api.get("/api/participants")}
    outcome = RehearsalOutcome()
    enrolment = 0
    while len(outcome.completed) < config.participants:
        if enrolment >= max_enrolments:
            raise RehearsalError(
                f"enrolled {enrolment} participants but only {len(outcome.completed)} completed; "
                "too many exclusions (lower --sensor-fault)"
            )
        code = f"R{config.seed:02d}-{enrolment + 1:03d}"
        while code in existing:
            enrolment += 1
            code = f"R{config.seed:02d}-{enrolment + 1:03d}"
        age, gender = draw_demographics(rng)
        participant = api.post("/api/participants", {"code": code, "age": age, "gender": gender})
        habits = draw_habits(rng, same_side_probability=config.same_side_probability)
        respondent = SimulatedRespondent(model=config.response_model, rng=rng, points=scale_points)
        fault_plan = FaultPlan(
            session=int(rng.integers(1, 5)) if enrolment in faulty else None,
            task=int(rng.integers(1, 4)),
        )
        excluded_reason: str | None = None
        for summary in participant["sessions"]:
            position = int(summary["position"])

            state = _run_session(
                api,
                session_id=int(summary["id"]),
                pedestrian_for_task=functools.partial(habits.pedestrian_for_task, rng),
                faults_for_task=functools.partial(fault_plan.faults_for, position),
                seed=config.seed * 10_000 + enrolment * 10 + position,
                timeout_s=config.step_timeout_s,
                outcome=outcome,
            )
            outcome.tasks_flagged += _count_flagged(state)
            flag = _sensor_fault_of(state)
            if flag is not None or state["status"] != "questionnaire":
                excluded_reason = f"sensor issue in session {position}, {flag or state['status']}"
                api.post(
                    f"/api/participants/{participant['id']}/exclude", {"reason": excluded_reason}
                )
                break
            _respond(
                api,
                state=state,
                respondent=respondent,
                items=items,
                rng=rng,
                seconds_per_item=config.seconds_per_item,
            )
            said = _DESCRIPTIONS.get(str(state.get("condition")), _PLAIN_DESCRIPTIONS)
            api.post(f"/api/sessions/{summary['id']}/finish", {"note": str(rng.choice(said))})
            if on_session_done is not None:
                on_session_done(code, position)
        if excluded_reason is None:
            api.post(
                f"/api/participants/{participant['id']}/complete",
                {"final_interview": _FINAL_INTERVIEW},
            )
            outcome.completed.append(code)
        else:
            outcome.excluded.append((code, excluded_reason))
        enrolment += 1
    return outcome
