# Motor force command on the mover (topic actuator/command), controller -> simulator or bridge.
# Sign: force > 0 pushes the mover down, away from its hardstop (compresses y).

uint8 MODE_DISABLED=0   # driver disabled, zero current (free-wheeling motor)
uint8 MODE_FORCE=1      # force control: apply `force`

# What produced the command (for logs and analysis; the actuator ignores it).
uint8 SOURCE_NONE=0
uint8 SOURCE_PLAYBACK=1    # open-loop optimal force, time since touchdown
uint8 SOURCE_FEEDBACK=2    # playback plus PD on y
uint8 SOURCE_LOCK_PULSE=3  # brief negative force holding the mover on its hardstop
uint8 SOURCE_HOLD=4        # holding force in flight
uint8 SOURCE_SAFE=5        # safe state (timeout, fault, shutdown)
uint8 SOURCE_MANUAL=6      # user or test

std_msgs/Header header        # stamp: time of the joint_states sample this command answers
uint8 mode                    # MODE_*
uint8 source                  # SOURCE_*
uint64 sequence               # counter of the controller, one per control period
float64 force                 # [N] commanded force (total)
float64 force_feedforward     # [N] part from trajectory playback
float64 force_feedback        # [N] part from feedback (PD)
