<?xml version="1.0"?>
<!--
  The picket MAVLink v2 dialect. Every message on the picket bus is a frame of this dialect,
  generated into Python by pymavlink's mavgen (comms/mavlink.py). Units: metres, seconds, radians.
  Every message carries `tick`, the world's simulation step it belongs to.
  Message ids 52000-52099 are picket's own (24-bit ids need MAVLink v2).
-->
<mavlink>
  <include>minimal.xml</include>
  <dialect>52</dialect>
  <enums>
    <enum name="PICKET_NODE_STATUS">
      <entry value="0" name="PICKET_NODE_ALIVE"><description>Running and commanding.</description></entry>
      <entry value="1" name="PICKET_NODE_FAILED"><description>Missed commands or lost liveliness; held still by the world.</description></entry>
      <entry value="2" name="PICKET_NODE_KILLED"><description>Process ended by a fault injection.</description></entry>
      <entry value="3" name="PICKET_NODE_EXITED"><description>Intruder that has crossed S and left the run.</description></entry>
    </enum>
    <enum name="PICKET_RUN_COMMAND">
      <entry value="0" name="PICKET_RUN_START"><description>The run starts.</description></entry>
      <entry value="1" name="PICKET_RUN_STOP"><description>The run ends; flush and exit.</description></entry>
    </enum>
    <enum name="PICKET_CMD_FLAGS" bitmask="true">
      <entry value="1" name="PICKET_CMD_COMPLIANT"><description>On contact with a neighbour, yield to it (k-intercepting closers, eq. 4.7).</description></entry>
      <entry value="2" name="PICKET_CMD_REQUEST_SCAN"><description>Take a range scan before the next observation (Ch. 8-10).</description></entry>
    </enum>
    <enum name="PICKET_FAULT_KIND">
      <entry value="0" name="PICKET_FAULT_DROP"><description>Bernoulli dropout.</description></entry>
      <entry value="1" name="PICKET_FAULT_BURST"><description>Gilbert-Elliott burst loss.</description></entry>
      <entry value="2" name="PICKET_FAULT_LATENCY"><description>Latency in ticks with jitter.</description></entry>
      <entry value="3" name="PICKET_FAULT_JAM"><description>Jamming disk.</description></entry>
      <entry value="4" name="PICKET_FAULT_PARTITION"><description>Partition into groups.</description></entry>
      <entry value="5" name="PICKET_FAULT_RANGE"><description>Comms range limit.</description></entry>
      <entry value="6" name="PICKET_FAULT_KILL"><description>Process killed.</description></entry>
    </enum>
  </enums>
  <messages>
    <message id="52000" name="PICKET_TICK">
      <description>World to node: start of the observation batch for one tick.</description>
      <field type="uint32_t" name="tick">Simulation step.</field>
      <field type="uint64_t" name="time_us" units="us">Simulation time.</field>
      <field type="uint16_t" name="n_frames">Frames that follow in this batch.</field>
      <field type="uint8_t" name="flags">Bit 0: intruder sensing active (t &gt;= t0).</field>
    </message>
    <message id="52001" name="ROBOT_OBS">
      <description>World to robot: its own state, as sensed.</description>
      <field type="uint32_t" name="tick">Simulation step.</field>
      <field type="uint16_t" name="index">Robot index (1-based, order on S).</field>
      <field type="uint8_t" name="status" enum="PICKET_NODE_STATUS">Node status.</field>
      <field type="double" name="c" units="m">Curvilinear coordinate on S (robots on a curve).</field>
      <field type="double" name="x" units="m">Planar x.</field>
      <field type="double" name="y" units="m">Planar y.</field>
      <field type="float" name="theta" units="rad">Heading (unicycle).</field>
      <field type="float" name="v" units="m/s">Speed (unicycle) or last applied u (curve).</field>
    </message>
    <message id="52002" name="INTRUDER_SIGHTING">
      <description>World to node: an intruder's position, as sensed (after t0 for robots; always for intruders about themselves).</description>
      <field type="uint32_t" name="tick">Simulation step.</field>
      <field type="uint16_t" name="intruder">Intruder index (1-based).</field>
      <field type="uint8_t" name="status" enum="PICKET_NODE_STATUS">Alive, or exited through S.</field>
      <field type="double" name="x" units="m">Planar x.</field>
      <field type="double" name="y" units="m">Planar y.</field>
      <field type="float" name="vx" units="m/s">Velocity x.</field>
      <field type="float" name="vy" units="m/s">Velocity y.</field>
    </message>
    <message id="52003" name="NEIGHBOUR_STATE">
      <description>Robot to its neighbours: its own coordinates at this tick. Sent by the robot itself, so comms faults act on it.</description>
      <field type="uint32_t" name="tick">Simulation step.</field>
      <field type="uint16_t" name="index">Sender's robot index.</field>
      <field type="uint8_t" name="status" enum="PICKET_NODE_STATUS">Sender status.</field>
      <field type="double" name="c" units="m">Curvilinear coordinate on S.</field>
      <field type="double" name="x" units="m">Planar x.</field>
      <field type="double" name="y" units="m">Planar y.</field>
      <field type="float" name="theta" units="rad">Heading.</field>
      <field type="float" name="u" units="m/s">Last command.</field>
    </message>
    <message id="52004" name="CURVE_CMD">
      <description>Robot to world: velocity along S, u = dc/dt (eq. 3.2), |u| &lt;= V_R.</description>
      <field type="uint32_t" name="tick">Simulation step this command answers.</field>
      <field type="float" name="u" units="m/s">Commanded velocity along S.</field>
      <field type="uint8_t" name="flags" enum="PICKET_CMD_FLAGS" display="bitmask">Command flags.</field>
    </message>
    <message id="52005" name="VELOCITY_CMD">
      <description>Intruder to world: planar velocity, |v| &lt;= V_I (eq. 3.1).</description>
      <field type="uint32_t" name="tick">Simulation step this command answers.</field>
      <field type="float" name="vx" units="m/s">Velocity x.</field>
      <field type="float" name="vy" units="m/s">Velocity y.</field>
    </message>
    <message id="52006" name="UNICYCLE_CMD">
      <description>Robot to world: unicycle command (eq. 7.2).</description>
      <field type="uint32_t" name="tick">Simulation step this command answers.</field>
      <field type="float" name="v" units="m/s">Linear speed.</field>
      <field type="float" name="omega" units="rad/s">Turn rate.</field>
      <field type="uint8_t" name="flags" enum="PICKET_CMD_FLAGS" display="bitmask">Command flags.</field>
    </message>
    <message id="52007" name="ROBOT_TRUTH">
      <description>World to intruder: the true position of one robot (the adversary knows the robots).</description>
      <field type="uint32_t" name="tick">Simulation step.</field>
      <field type="uint16_t" name="index">Robot index.</field>
      <field type="uint8_t" name="status" enum="PICKET_NODE_STATUS">Robot status.</field>
      <field type="double" name="c" units="m">Curvilinear coordinate on S.</field>
      <field type="double" name="x" units="m">Planar x.</field>
      <field type="double" name="y" units="m">Planar y.</field>
    </message>
    <message id="52008" name="NODE_STATUS">
      <description>World to nodes: a node changed status (failed, killed, exited).</description>
      <field type="uint32_t" name="tick">Simulation step.</field>
      <field type="uint16_t" name="node">Node number.</field>
      <field type="uint8_t" name="status" enum="PICKET_NODE_STATUS">New status.</field>
    </message>
    <message id="52010" name="RUN_CONTROL">
      <description>World or launcher to nodes: run control.</description>
      <field type="uint32_t" name="tick">Simulation step.</field>
      <field type="uint8_t" name="command" enum="PICKET_RUN_COMMAND">Command.</field>
      <field type="uint8_t" name="reason">0 finished, 1 interrupted, 2 error.</field>
    </message>
    <message id="52011" name="FAULT_EVENT">
      <description>A fault injected at run time, or scheduled by the scenario.</description>
      <field type="uint32_t" name="tick">Tick it takes effect.</field>
      <field type="uint8_t" name="kind" enum="PICKET_FAULT_KIND">Fault kind.</field>
      <field type="uint16_t" name="target">Node number, or 0 for everyone.</field>
      <field type="float" name="x" units="m">Centre x (jam).</field>
      <field type="float" name="y" units="m">Centre y (jam).</field>
      <field type="float" name="radius" units="m">Radius (jam, range).</field>
      <field type="float" name="p">Probability (dropout).</field>
      <field type="uint32_t" name="duration">Duration in ticks, 0 for the rest of the run.</field>
      <field type="uint16_t" name="ticks">Latency in ticks.</field>
      <field type="uint16_t" name="jitter">Latency jitter in ticks.</field>
      <field type="uint8_t[64]" name="groups">Partition: group number + 1 of each system id (0: not listed).</field>
      <extensions/>
      <field type="uint32_t" name="request">Runtime injection: the request id its FAULT_ACK names (0: none).</field>
      <field type="float" name="p_gb">Burst: probability of going from the good state to the bad per frame.</field>
      <field type="float" name="p_bg">Burst: probability of going from the bad state to the good per frame.</field>
      <field type="float" name="loss_good">Burst: loss probability in the good state.</field>
      <field type="float" name="loss_bad">Burst: loss probability in the bad state.</field>
    </message>
    <message id="52012" name="FAULT_ACK">
      <description>World to `picket fault`: a runtime injection was applied (at tick) or rejected (why).</description>
      <field type="uint32_t" name="request">The request id of the FAULT_EVENT.</field>
      <field type="uint32_t" name="tick">Applied: the tick from which it acts. Rejected: the tick of the rejection.</field>
      <field type="uint8_t" name="applied">1 applied, 0 rejected.</field>
      <field type="char[80]" name="reason">Rejected: why (empty when applied).</field>
    </message>
    <message id="52020" name="CELL_SCAN">
      <description>Robot to teammates: it scanned a cell (IGD, Ch. 7).</description>
      <field type="uint32_t" name="tick">Simulation step.</field>
      <field type="uint16_t" name="robot">Scanning robot.</field>
      <field type="uint16_t" name="cell">Cell index.</field>
      <field type="uint32_t" name="scan_tick">Tick of the scan.</field>
      <field type="uint16_t" name="period">Monitoring period.</field>
    </message>
    <message id="52021" name="SCAN_SET">
      <description>Robot to teammates: its scan set of the current monitoring period, as a bit field (IGD).</description>
      <field type="uint32_t" name="tick">Simulation step.</field>
      <field type="uint16_t" name="robot">Whose data: the sender, or the originator of a relayed frame.</field>
      <field type="uint16_t" name="period">Monitoring period.</field>
      <field type="uint8_t" name="which">0: cells the sender scanned itself; 1: cells scanned by anyone, as it knows.</field>
      <field type="uint8_t[64]" name="bits">Bit c set when cell c was scanned in the period (512 cells).</field>
    </message>
    <message id="52022" name="IGD_INTENT">
      <description>Robot to teammates: its chosen target cell and game mode for this epoch (IGD).</description>
      <field type="uint32_t" name="tick">Simulation step.</field>
      <field type="uint16_t" name="robot">Sender.</field>
      <field type="uint16_t" name="cell">Current cell.</field>
      <field type="uint16_t" name="target">Target cell.</field>
      <field type="uint8_t" name="mode">0 cooperative, 1 non-cooperative, 2 absent-search.</field>
    </message>
    <message id="52023" name="LAST_SCAN">
      <description>Robot to teammates: when each cell was last scanned by anyone, as it knows (IGD, mu4).</description>
      <field type="uint32_t" name="tick">Simulation step.</field>
      <field type="uint16_t" name="robot">Whose data: the sender, or the originator of a relayed frame.</field>
      <field type="uint16_t" name="first_cell">Cell of scan_tick[0].</field>
      <field type="uint32_t[48]" name="scan_tick">Tick of the last scan + 1 (0: never).</field>
    </message>
    <message id="52024" name="LINK_STATE">
      <description>Robot to teammates: which teammates it hears and where it is (IGD connected components); relayed inside a component with the original robot and tick.</description>
      <field type="uint32_t" name="tick">Simulation step.</field>
      <field type="uint16_t" name="robot">Whose data: the sender, or the originator of a relayed frame.</field>
      <field type="uint64_t" name="up_mask">Bit j-1 set when the link from robot j is up.</field>
      <field type="uint16_t" name="cell">The robot's cell at this tick.</field>
    </message>
    <message id="52025" name="INTRUDER_ENTRY">
      <description>Intruder to world: where it appears (IGD: its least-risk entry point or cell).</description>
      <field type="uint32_t" name="tick">Simulation step.</field>
      <field type="double" name="x" units="m">Entry x.</field>
      <field type="double" name="y" units="m">Entry y.</field>
    </message>
    <message id="52029" name="TEAM_CELLS">
      <description>Robot to teammates (IGD): the cell where it last knew each teammate to be, and how many decision epochs ago; part of the epoch's snapshot, relayed inside a component with the original robot and tick.</description>
      <field type="uint32_t" name="tick">Simulation step.</field>
      <field type="uint16_t" name="robot">Whose data: the sender, or the originator of a relayed frame.</field>
      <field type="uint16_t[64]" name="cell">Last-known cell of robot k+1 (65535: no record).</field>
      <field type="uint8_t[64]" name="age">Decision epochs since that cell was known (255: no record).</field>
    </message>
    <message id="52030" name="RANGE_SCAN">
      <description>World to robot: a block of range-sensor rays (Ch. 8-10), taken on request.</description>
      <field type="uint32_t" name="tick">Simulation step.</field>
      <field type="uint16_t" name="first_ray">Index of the first ray in this block.</field>
      <field type="uint16_t" name="n_rays">Rays in the whole scan.</field>
      <field type="float" name="angle0" units="rad">Angle of ray 0 (world frame).</field>
      <field type="float" name="dangle" units="rad">Angle step between rays.</field>
      <field type="float[32]" name="ranges" units="m">Ranges; -1 when the ray hit nothing within R.</field>
    </message>
    <message id="52031" name="CHAIN_WAYPOINT">
      <description>Leader-follower chain (PESA, Ch. 8-9): heading and switching position passed robot k to k+1.</description>
      <field type="uint32_t" name="tick">Simulation step.</field>
      <field type="uint16_t" name="sender">Sender index in the chain.</field>
      <field type="uint16_t" name="step">Switching step.</field>
      <field type="float" name="x" units="m">Switching position x.</field>
      <field type="float" name="y" units="m">Switching position y.</field>
      <field type="float" name="heading" units="rad">Heading.</field>
      <field type="float" name="length" units="m">Segment length.</field>
      <field type="uint16_t" name="reached">Index (in the sender's path) of the switching position the sender last reached.</field>
      <field type="uint8_t" name="role">0 leader, 1 follower, 2 alone (Ch. 10).</field>
    </message>
  </messages>
</mavlink>
