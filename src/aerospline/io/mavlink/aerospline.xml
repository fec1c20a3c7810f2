<?xml version="1.0"?>
<!-- aerospline's MAVLink 2 dialect: the messages between the ground station, the on-board
     companions and the aircraft that no standard dialect carries (docs/flying-system.md).
     Message ids 53700-53719 are reserved for it; tests/io/test_mavlink_dialect.py checks that no
     dialect shipped with pymavlink uses them. After an edit, regenerate the Python module:
     python -m aerospline.io.mavlink.generate -->
<mavlink>
  <include>common.xml</include>
  <version>3</version>
  <dialect>0</dialect>
  <enums>
    <enum name="AS_LEG_KIND">
      <description>What a trajectory piece is flown for.</description>
      <entry value="0" name="AS_LEG_KIND_SEARCH">
        <description>A search route through probable target locations.</description>
      </entry>
      <entry value="1" name="AS_LEG_KIND_ORBIT">
        <description>A confirmation orbit around a detected target.</description>
      </entry>
      <entry value="2" name="AS_LEG_KIND_HOME">
        <description>The way back to the goal.</description>
      </entry>
    </enum>
    <enum name="AS_PIECE_FLAGS" bitmask="true">
      <description>Flags of a trajectory piece.</description>
      <entry value="1" name="AS_PIECE_FLAGS_LAST">
        <description>The last piece of its trajectory: the path ends at its end.</description>
      </entry>
    </enum>
    <enum name="AS_PIECE_RESULT">
      <description>What the receiver did with a trajectory piece.</description>
      <entry value="0" name="AS_PIECE_RESULT_ACCEPTED">
        <description>Stored; it will be flown at its start time.</description>
      </entry>
      <entry value="1" name="AS_PIECE_RESULT_INVALID">
        <description>Rejected: a field out of range.</description>
      </entry>
      <entry value="2" name="AS_PIECE_RESULT_STALE">
        <description>Rejected: it belongs to a phase older than the one being flown.</description>
      </entry>
    </enum>
    <enum name="AS_REPORT_KIND">
      <description>What a target report says.</description>
      <entry value="0" name="AS_REPORT_KIND_DETECTED">
        <description>The sensor saw the target.</description>
      </entry>
      <entry value="1" name="AS_REPORT_KIND_CONFIRMED">
        <description>The confirmation orbit around the target is complete.</description>
      </entry>
    </enum>
  </enums>
  <messages>
    <message id="53700" name="AS_MISSION_CLOCK">
      <description>The mission epoch and time scale: mission time = time_scale x (wall time - epoch). Sent by the ground station.</description>
      <field type="uint64_t" name="epoch_unix_us" units="us">Wall-clock instant (UNIX time) at which mission time is 0.</field>
      <field type="float" name="time_scale">Mission seconds per wall second (1 in the field).</field>
    </message>
    <message id="53701" name="AS_TRAJECTORY_PIECE">
      <description>One clamped uniform quartic B-spline piece of 12 control points (the compact form of a trajectory segment), ground to companion.</description>
      <field type="double" name="start_time" units="s">Mission time at which the piece starts.</field>
      <field type="float" name="speed" units="m/s">Desired airspeed along the piece.</field>
      <field type="uint32_t" name="segment_index">Index of the piece in its trajectory (0 first).</field>
      <field type="int32_t[24]" name="control_points" units="cm">Control points (north, east) x 12, from the mission origin in the local frame.</field>
      <field type="uint16_t" name="vehicle">Index of the vehicle in the mission's team (0 first).</field>
      <field type="uint16_t" name="phase">Mission phase (re-plan count) the piece belongs to.</field>
      <field type="uint8_t" name="leg_kind" enum="AS_LEG_KIND">What the trajectory is flown for.</field>
      <field type="uint8_t" name="flags" enum="AS_PIECE_FLAGS" display="bitmask">Piece flags.</field>
      <extensions/>
      <field type="uint16_t" name="confirm_target">1 + index of the target whose confirmation orbit ends at the end of this piece (0: none); the companion reports the confirmation when it passes there.</field>
    </message>
    <message id="53702" name="AS_PIECE_ACK">
      <description>Receipt of one trajectory piece, companion to ground.</description>
      <field type="uint32_t" name="segment_index">Index of the piece acknowledged.</field>
      <field type="uint16_t" name="vehicle">Index of the vehicle.</field>
      <field type="uint16_t" name="phase">Phase of the piece acknowledged.</field>
      <field type="uint8_t" name="result" enum="AS_PIECE_RESULT">What was done with it.</field>
    </message>
    <message id="53703" name="AS_PIECES_REQUEST">
      <description>A companion asks for the pieces of its current trajectory that end after from_time (after a restart, or after a gap in segment indices).</description>
      <field type="double" name="from_time" units="s">Mission time from which pieces are wanted.</field>
      <field type="uint16_t" name="vehicle">Index of the vehicle.</field>
      <field type="uint16_t" name="request_id">Echoed in the AS_RETASK that answers it.</field>
    </message>
    <message id="53704" name="AS_RETASK">
      <description>Ground to companion: drop every stored piece that starts at or after from_time; n_pieces new pieces of phase follow, from first_segment on.</description>
      <field type="double" name="from_time" units="s">Mission time from which the stored pieces are replaced.</field>
      <field type="uint32_t" name="first_segment">Segment index of the first piece that follows.</field>
      <field type="uint16_t" name="vehicle">Index of the vehicle.</field>
      <field type="uint16_t" name="phase">Phase of the pieces that follow.</field>
      <field type="uint16_t" name="n_pieces">Number of pieces that follow.</field>
      <field type="uint16_t" name="request_id">The AS_PIECES_REQUEST answered, 0 when unsolicited.</field>
    </message>
    <message id="53705" name="AS_COORDINATION_STATE">
      <description>A vehicle's coordination state, broadcast to the other vehicles at the mission's network rate.</description>
      <field type="double" name="mission_time" units="s">Mission time at which xi was evaluated.</field>
      <field type="float" name="xi" units="s">Coordination state xi = eta(l) of the vehicle.</field>
      <field type="float" name="xi_rate">Commanded rate of xi (the consensus output u), mission seconds per second (1 on schedule).</field>
      <field type="uint16_t" name="vehicle">Index of the vehicle.</field>
      <field type="uint16_t" name="phase">Phase the vehicle is flying.</field>
    </message>
    <message id="53706" name="AS_TARGET_REPORT">
      <description>A detection or a confirmation of a target, companion to ground; repeated until acknowledged.</description>
      <field type="double" name="mission_time" units="s">Mission time of the detection or confirmation.</field>
      <field type="int32_t" name="north" units="cm">Vehicle position at that time, north of the mission origin.</field>
      <field type="int32_t" name="east" units="cm">Vehicle position at that time, east of the mission origin.</field>
      <field type="uint16_t" name="vehicle">Index of the vehicle.</field>
      <field type="uint16_t" name="target">Index of the target in the mission (0 first).</field>
      <field type="uint16_t" name="location">Index of the probable location at which it was seen.</field>
      <field type="uint16_t" name="report_id">Sender's report number, echoed in AS_REPORT_ACK.</field>
      <field type="uint8_t" name="kind" enum="AS_REPORT_KIND">Detection or confirmation.</field>
    </message>
    <message id="53707" name="AS_REPORT_ACK">
      <description>Ground to companion: a target report was received.</description>
      <field type="uint16_t" name="vehicle">Index of the vehicle.</field>
      <field type="uint16_t" name="report_id">The report acknowledged.</field>
    </message>
  </messages>
</mavlink>
