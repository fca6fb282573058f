# Copyright 2026 The infopath_ros authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
MAVLink commands to a simulated PX4 vehicle and their COMMAND_ACKs (PX4_MAVLINK.md §4).

COMMAND_LONG and COMMAND_INT to our sysid (or 0) and compid 1 (or 0), each ACKed to the
requester (every retry too): ARM_DISARM (pre-arm checks, 21196 forces), DO_SET_MODE (and
SET_MODE), NAV_TAKEOFF, NAV_LAND, NAV_RETURN_TO_LAUNCH, DO_FLIGHTTERMINATION,
SET/GET_MESSAGE_INTERVAL, REQUEST_MESSAGE, REQUEST_AUTOPILOT_CAPABILITIES; anything else
is UNSUPPORTED. Commands for another system or component are ignored (counted). What a
command does is the :class:`~.commander.Commander`'s or the
:class:`~.telemetry.Telemetry`'s; this module decodes it and answers.
"""

import math

from ..mavlink.link import mavlink as M, PX4_MODES

FORCE_ARM_MAGIC = 21196

_MODE_NAMES = {v: k for k, v in PX4_MODES.items()}
_COMP_MISSIONPLANNER = 190


class CommandHandler:
    """
    Decode, run and ACK the commands a vehicle receives.

    Parameters
    ----------
    vehicle : SimVehicle
        Its commander, telemetry, target check, counters and send.

    """

    def __init__(self, vehicle):
        self.vehicle = vehicle
        self._source = (0, 0)   # (sysid, compid) of the command being handled

    def _ack(self, link, msg, command, result):
        self.vehicle.send(link, M.MAVLink_command_ack_message(command, result, 0, 0,
                                                              msg.get_srcSystem(),
                                                              msg.get_srcComponent()))

    def on_command(self, link, msg):
        """COMMAND_LONG / COMMAND_INT: run, ACK, then send what the command asked for."""
        v = self.vehicle
        if not v.for_me(msg.target_system, msg.target_component):
            return
        if msg.get_msgId() == M.MAVLINK_MSG_ID_COMMAND_INT:
            p = [msg.param1, msg.param2, msg.param3, msg.param4,
                 float('nan') if msg.x == 0x7FFFFFFF else msg.x * 1e-7,
                 float('nan') if msg.y == 0x7FFFFFFF else msg.y * 1e-7, msg.z]
        else:
            p = [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6,
                 msg.param7]
        handler = _COMMANDS.get(msg.command)
        self._source = (msg.get_srcSystem(), msg.get_srcComponent())
        after = None
        if handler is None:
            result = M.MAV_RESULT_UNSUPPORTED
        else:
            try:
                out = handler(self, link, p)
            except (ValueError, OverflowError, TypeError):
                # NaN/inf where an integer is needed (e.g. a mode number): refuse, but ACK.
                v.stats['handler_errors'] += 1
                out = M.MAV_RESULT_DENIED
            result, after = out if isinstance(out, tuple) else (out, None)
        self._ack(link, msg, msg.command, result)
        if after is not None:
            after()

    def on_set_mode(self, link, msg):
        """SET_MODE: DO_SET_MODE with the custom mode's main and sub mode, ACKed as it."""
        v = self.vehicle
        if msg.target_system not in (0, v.sysid):
            v.stats['ignored_target'] += 1
            return
        main, sub = (msg.custom_mode >> 16) & 0xFF, (msg.custom_mode >> 24) & 0xFF
        p = [float(msg.base_mode), float(main), float(sub)] + [0.0] * 4
        self._source = (msg.get_srcSystem(), msg.get_srcComponent())
        result = self._set_mode(link, p)
        self._ack(link, msg, M.MAV_CMD_DO_SET_MODE, result)

    def _arm(self, link, p):
        # MAVSDK sends NaN for unused parameters.
        force = math.isfinite(p[1]) and int(round(p[1])) == FORCE_ARM_MAGIC
        if p[0] == 1.0:
            return self.vehicle.commander.request_arm(force)
        if p[0] == 0.0:
            return self.vehicle.commander.request_disarm(force)
        return M.MAV_RESULT_DENIED

    def _set_mode(self, link, p):
        base = int(p[0])
        if not base & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return M.MAV_RESULT_DENIED
        main, sub = int(p[1]), int(p[2])
        if main == 4 and sub == 0:
            sub = 4  # PX4: AUTO without a sub mode means Mission.
        name = _MODE_NAMES.get((main, sub))
        if name is None:
            if main == 4:
                self.vehicle.statustext(M.MAV_SEVERITY_CRITICAL, 'Unsupported auto mode\t')
                return M.MAV_RESULT_TEMPORARILY_REJECTED
            return M.MAV_RESULT_DENIED
        # Commander prints the rejection of a DO_SET_MODE only for component 190.
        return self.vehicle.commander.set_mode_request(
            name, announce=self._source[1] == _COMP_MISSIONPLANNER)

    def _takeoff(self, link, p):
        return self.vehicle.commander.takeoff(float(p[6]), float(p[4]), float(p[5]), p[3])

    def _land(self, link, p):
        return self.vehicle.commander.land(p[3])

    def _rtl(self, link, p):
        return self.vehicle.commander.return_to_launch()

    def _terminate(self, link, p):
        if p[0] > 0.5:
            self.vehicle.commander.terminate()
        return M.MAV_RESULT_ACCEPTED

    def _set_message_interval(self, link, p):
        return self.vehicle.telemetry.set_interval(link, int(p[0]), float(p[1]))

    def _get_message_interval(self, link, p):
        msg_id = int(p[0])
        us = self.vehicle.telemetry.interval_us(link, msg_id)
        return M.MAV_RESULT_ACCEPTED, lambda: self.vehicle.send(
            link, M.MAVLink_message_interval_message(msg_id, us))

    def _request_message(self, link, p):
        msg = self.vehicle.telemetry.build(int(p[0]))
        if msg is None:
            return M.MAV_RESULT_DENIED
        return M.MAV_RESULT_ACCEPTED, lambda: self.vehicle.send(link, msg)

    def _request_capabilities(self, link, p):
        if p[0] != 1.0:
            return M.MAV_RESULT_ACCEPTED
        return M.MAV_RESULT_ACCEPTED, lambda: self.vehicle.send(
            link, self.vehicle.telemetry.msg_autopilot_version())


_COMMANDS = {
    M.MAV_CMD_COMPONENT_ARM_DISARM: CommandHandler._arm,
    M.MAV_CMD_DO_SET_MODE: CommandHandler._set_mode,
    M.MAV_CMD_NAV_TAKEOFF: CommandHandler._takeoff,
    M.MAV_CMD_NAV_LAND: CommandHandler._land,
    M.MAV_CMD_NAV_RETURN_TO_LAUNCH: CommandHandler._rtl,
    M.MAV_CMD_DO_FLIGHTTERMINATION: CommandHandler._terminate,
    M.MAV_CMD_SET_MESSAGE_INTERVAL: CommandHandler._set_message_interval,
    M.MAV_CMD_GET_MESSAGE_INTERVAL: CommandHandler._get_message_interval,
    M.MAV_CMD_REQUEST_MESSAGE: CommandHandler._request_message,
    M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: CommandHandler._request_capabilities,
}
