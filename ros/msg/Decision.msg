# One decision of an apomdp session: the user's observed state and the action chosen for it.
# The same fields as the apomdp_msgs/msg/Decision schema of `apomdp export` MCAP recordings.
string session_id
uint32 step              # accepted steps so far, this one included (1-based)
uint16[] observation     # the user's state: one 1-based level per variable, in variable order
string[] variables       # the variables' names, in the same order
uint16 action            # the action's index
string action_name
float64 reward           # model reward R(s, a) of the action at acting time
float64 mean_entropy     # mean transition entropy H(T) at acting time
uint32 policy_version    # version of the policy that chose the action (1 = the initial one)
bool override            # an operator chose the action instead of the policy
uint16 suggested_action  # the policy's own action
float64 value_impact     # expected value impact sum P(s'|s,a) V(s') - V(s) (the SVR term)
float64 info_bonus       # what the reward scheme adds to it (ISVR's entropy term, ...)
string[] top_actions     # why: the best actions at the belief, best first
float64[] top_values     # their values Q(b, a)
bool complete            # the session is complete after this step (no more steps)
