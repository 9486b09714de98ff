"""Moved to `study_app.design.protocol`; this name stays for the many modules that import it."""

from study_app.design.protocol import (
    AnalysisPlan,
    Counterbalancing,
    Factor,
    InstrumentChoice,
    Interviews,
    LoadedProtocol,
    Prediction,
    Protocol,
    ProtocolError,
    QuestionnairePlan,
    RobotSection,
    SessionPlan,
    StudyInfo,
    Task,
    load_protocol,
    parse_protocol,
)

__all__ = [
    "AnalysisPlan",
    "Counterbalancing",
    "Factor",
    "InstrumentChoice",
    "Interviews",
    "LoadedProtocol",
    "Prediction",
    "Protocol",
    "ProtocolError",
    "QuestionnairePlan",
    "RobotSection",
    "SessionPlan",
    "StudyInfo",
    "Task",
    "load_protocol",
    "parse_protocol",
]
