# The paper's go-through / go-around study: 8 differently initialised plans in one batch, grouped
# into distinct solutions and ranked by total objective. The shipped scene brings the point robot
# (r = 1.5), the reference start (-3, -7) and goal (3, 18) and the paper's settings.
scene: narrow_gap
seeds: 8
seed: 0
