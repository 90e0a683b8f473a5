# The learned transition model of an apomdp session, at one step.
# The same fields as the apomdp_msgs/msg/ModelSummary schema of `apomdp export` recordings.
string session_id
uint32 step              # accepted steps so far
uint32 samples           # transitions integrated
float64 effective_samples  # total effective count (equal to samples without forgetting)
float64 mean_entropy     # mean transition entropy H(T)
uint32 policy_version    # version of the acting policy
uint32 n_states
uint16 n_actions
float64 prior            # pseudo-count of every cell
# The observed cells of the flat counts N[a, s, s'] (parallel arrays; s and s' are flat
# state indices, first variable slowest). Empty for a factored model.
uint16[] cell_action
uint32[] cell_state
uint32[] cell_next_state
float64[] cell_count
