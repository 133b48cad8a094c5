"""CiA 402 drive state machine as data tables (statusword decoding, controlword commands).

Statusword values are what our simulated drives report (bit 9 "remote" set), and what canopen's
``BaseNode402.state`` recognises. Transition numbers are those of CiA 402 (Fig. "state machine").
"""

from __future__ import annotations

# state -> (mask, value) of the statusword, and the statusword a drive reports in it
STATES: dict[str, tuple[int, int, int]] = {
    "NOT READY TO SWITCH ON": (0x4F, 0x00, 0x0200),
    "SWITCH ON DISABLED": (0x4F, 0x40, 0x0240),
    "READY TO SWITCH ON": (0x6F, 0x21, 0x0221),
    "SWITCHED ON": (0x6F, 0x23, 0x0223),
    "OPERATION ENABLED": (0x6F, 0x27, 0x0227),
    "QUICK STOP ACTIVE": (0x6F, 0x07, 0x0207),
    "FAULT REACTION ACTIVE": (0x4F, 0x0F, 0x020F),
    "FAULT": (0x4F, 0x08, 0x0208),
}

# (from state, command) -> to state; commands are decoded from the controlword by COMMANDS
TRANSITIONS: dict[tuple[str, str], str] = {
    ("SWITCH ON DISABLED", "shutdown"): "READY TO SWITCH ON",                  # 2
    ("READY TO SWITCH ON", "switch on"): "SWITCHED ON",                        # 3
    ("READY TO SWITCH ON", "enable operation"): "OPERATION ENABLED",           # 3 + 4
    ("SWITCHED ON", "enable operation"): "OPERATION ENABLED",                  # 4
    ("OPERATION ENABLED", "disable operation"): "SWITCHED ON",                 # 5
    ("SWITCHED ON", "shutdown"): "READY TO SWITCH ON",                         # 6
    ("READY TO SWITCH ON", "disable voltage"): "SWITCH ON DISABLED",           # 7
    ("READY TO SWITCH ON", "quick stop"): "SWITCH ON DISABLED",                # 7
    ("OPERATION ENABLED", "shutdown"): "READY TO SWITCH ON",                   # 8
    ("SWITCHED ON", "disable voltage"): "SWITCH ON DISABLED",                  # 10
    ("SWITCHED ON", "quick stop"): "SWITCH ON DISABLED",                       # 10
    ("OPERATION ENABLED", "disable voltage"): "SWITCH ON DISABLED",            # 9
    ("OPERATION ENABLED", "quick stop"): "QUICK STOP ACTIVE",                  # 11
    ("QUICK STOP ACTIVE", "disable voltage"): "SWITCH ON DISABLED",            # 12
    ("QUICK STOP ACTIVE", "enable operation"): "OPERATION ENABLED",            # 16
    ("FAULT", "fault reset"): "SWITCH ON DISABLED",                            # 15
}

# command -> (mask, value) of the controlword (bits 0-3 and 7)
COMMANDS: dict[str, tuple[int, int]] = {
    "shutdown": (0x87, 0x06),
    "switch on": (0x8F, 0x07),
    "disable operation": (0x8F, 0x07),
    "enable operation": (0x8F, 0x0F),
    "disable voltage": (0x82, 0x00),
    "quick stop": (0x86, 0x02),
}
CONTROLWORD = {"shutdown": 0x06, "switch on": 0x07, "enable operation": 0x0F,
               "disable voltage": 0x00, "quick stop": 0x02, "fault reset": 0x80,
               "disable operation": 0x07}


def state_of(statusword: int) -> str:
    for name, (mask, value, _) in STATES.items():
        if statusword & mask == value:
            return name
    return "UNKNOWN"


def statusword_of(state: str) -> int:
    return STATES[state][2]


def next_state(state: str, controlword: int, previous: int) -> str:
    """The state after a controlword write (fault reset acts on the rising edge of bit 7)."""
    if state == "FAULT":
        rising = controlword & 0x80 and not previous & 0x80
        return TRANSITIONS[(state, "fault reset")] if rising else state
    for command, (mask, value) in COMMANDS.items():
        if controlword & mask == value and (state, command) in TRANSITIONS:
            return TRANSITIONS[(state, command)]
    return state
