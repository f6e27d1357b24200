"""The emolink wire protocol, version 1: a pure codec (no I/O). protocol.md is its spec.

Every websocket message is one unfragmented binary frame holding one msgpack value:

* a client's POINT is a bare msgpack ``bin`` of ``dims`` bytes (quantised coordinates);
* every other message is a msgpack array whose first element is the message type.

``constants`` holds the limits and codes, ``fields`` the field rules, ``names`` the rules of a
participant's name (``check_name``, ``name_key``), ``messages`` the frozen message classes
(which validate themselves), ``codec`` the two parsers and the state table.
"""

from .codec import TRANSITIONS, ConnState, next_state, parse_client, parse_hub, wire_name
from .constants import (
    FLAG_FULL,
    MAX_CLIENT_MESSAGE_BYTES,
    MAX_HUB_MESSAGE_BYTES,
    MAX_ID,
    MAX_MEMBERS_PAGE,
    MAX_MODEL_ID_BYTES,
    MAX_NAME_BYTES,
    MAX_NOTICE_BYTES,
    MAX_REGIONS,
    MAX_ROOM_BYTES,
    MAX_SUBSCRIBE_IDS,
    MAX_TEXT_BYTES,
    MAX_TOKEN_BYTES,
    MAX_WINDOW,
    PROTOCOL_VERSION,
    Q_MAX,
    RESUME_SECRET_BYTES,
    ROLE_SEND,
    ROLE_VIEW,
    ROLES_ALL,
    SUMMARY_GRID,
    CloseCode,
    ErrorCode,
    MsgType,
    dequantise,
    quantise,
    record_dtype,
    ws_frame_overhead,
)
from .fields import check_text
from .messages import (
    CLASS_ENDED,
    REMOVED,
    ClientMessage,
    Entered,
    ErrorMsg,
    Frame,
    Hello,
    HelloOptions,
    HubMessage,
    HubNotice,
    Kick,
    Members,
    MembersAsk,
    ModelMsg,
    Notice,
    Point,
    RateMsg,
    Status,
    Subscribe,
    Summary,
    Welcome,
    WelcomeOptions,
)
from .names import NAME_EMPTY, NAME_INVISIBLE, check_name, name_key

__all__ = [
    "FLAG_FULL", "MAX_CLIENT_MESSAGE_BYTES", "MAX_HUB_MESSAGE_BYTES", "MAX_ID",
    "MAX_MEMBERS_PAGE", "MAX_REGIONS", "MAX_SUBSCRIBE_IDS", "MAX_WINDOW", "SUMMARY_GRID",
    "Members", "MembersAsk", "Subscribe", "Summary",
    "CLASS_ENDED", "REMOVED", "Entered", "HubNotice", "MAX_NOTICE_BYTES", "Notice",
    "MAX_MODEL_ID_BYTES", "MAX_NAME_BYTES", "MAX_ROOM_BYTES", "MAX_TEXT_BYTES",
    "MAX_TOKEN_BYTES", "PROTOCOL_VERSION", "Q_MAX", "RESUME_SECRET_BYTES", "ROLES_ALL",
    "ROLE_SEND", "ROLE_VIEW", "TRANSITIONS", "ClientMessage", "CloseCode", "ConnState",
    "ErrorCode", "ErrorMsg", "Frame", "Hello", "HelloOptions", "HubMessage", "Kick", "ModelMsg",
    "MsgType", "NAME_EMPTY", "NAME_INVISIBLE", "Point", "RateMsg", "Status", "Welcome",
    "WelcomeOptions", "check_name", "check_text", "dequantise", "name_key",
    "next_state", "parse_client", "parse_hub", "quantise", "record_dtype", "wire_name",
    "ws_frame_overhead",
]
