-- Closure of walks that return to their start (out-and-back trials): the PDR position at the
-- walk's last step against the position before its first step, relative to the distance walked,
-- and the turn measured as the change of step heading from the walk's first to its last steps:
-- the median heading of the last floor(n/4) steps (at least one) minus that of the first
-- floor(n/4). This is the project's one definition of a walk's turn (the tests use this file). The
-- median, not the mean: a step of the turn itself that falls into a quarter (legs of unequal
-- length, a step inferred inside the turn, the first step out of a stand) moves the median of a
-- leg's headings by at most a neighbour's difference, the mean by its share of the whole turn.
-- Only a walk that the manifest says returns to its start (segments.returns_to_start) has a
-- closure error and a turn; every other walk of known length keeps its row (steps, PDR distance)
-- with NULL closure and turn and the reason: the end point of a walk that does not come back is
-- no error, and the PDR track cannot tell which walks came back. A walk with a gap of dropped
-- samples across which the heading is unknown (steps.heading_gap_s: inside a turn, or longer than
-- [heading] unknown_gap_s) before any but its first step gets no closure or turn either: the
-- heading bridged across a lost U-turn read 336°, across a 60 s clock jump −396°. So does one
-- before its first step when more than a second of that gap lies inside the walk's segment (the
-- walk began before the hole: 5 s lost 1.6 s after a walk's start left the step after the hole
-- as its first, and a closure of 40 % that was data loss).
with segs as (
    select recording_id, segment_id, start_s, end_s, walked_distance_m, returns_to_start
    from segments
    where walked_distance_m is not null
),
tr as (
    select t.*, s.heading_gap_s, s.t_start_s as step_start_s, g.start_s as seg_start_s, g.segment_id,
           g.walked_distance_m, g.returns_to_start,
           row_number() over (partition by t.recording_id, g.segment_id order by t.step_index) as k_first,
           row_number() over (partition by t.recording_id, g.segment_id order by t.step_index desc) as k_last,
           count(*) over (partition by t.recording_id, g.segment_id) as n_seg
    from trajectory t
    join steps s on s.recording_id = t.recording_id and s.step_index = t.step_index
    join segs g on g.recording_id = t.recording_id
     and (s.t_start_s + s.t_end_s) / 2 >= g.start_s and (s.t_start_s + s.t_end_s) / 2 < g.end_s
),
voiding as (
    -- does this step's heading gap void the walk's closure: any step but the first, or the first
    -- when more than 1 s of its gap lies inside the segment
    select *, k_first > 1 or least(heading_gap_s, step_start_s - seg_start_s) > 1.0 as counts
    from tr
),
ends as (
    select recording_id, segment_id, any_value(walked_distance_m) as walked_distance_m,
           any_value(returns_to_start) as returns_to_start,
           count(*) as n_steps,
           min(step_index) as first_step_index,
           max(step_index) as last_step_index,
           -- start point: position before the first step = its end point minus its own displacement
           max(case when k_first = 1 then x_m - step_length_m * cos(heading_rad) end) as x_start_m,
           max(case when k_first = 1 then y_m - step_length_m * sin(heading_rad) end) as y_start_m,
           max(case when k_last = 1 then x_m end) as x_end_m,
           max(case when k_last = 1 then y_m end) as y_end_m,
           sum(step_length_m) as pdr_distance_m,
           max(case when counts then heading_gap_s end) as gap_s,
           arg_max(case when counts then step_start_s end, case when counts then heading_gap_s end) as gap_step_s,
           -- the legs' headings: medians over the first and the last quarter of the walk's steps
           -- (n_seg / 4 is a real division: k <= n/4 keeps floor(n/4) steps)
           median(case when k_first <= greatest(1, n_seg / 4) then heading_rad end) as heading_first_rad,
           median(case when k_last <= greatest(1, n_seg / 4) then heading_rad end) as heading_last_rad
    from voiding
    group by recording_id, segment_id
),
final as (
    select
        recording_id,
        segment_id,
        n_steps,
        first_step_index,
        last_step_index,
        walked_distance_m,
        pdr_distance_m,
        returns_to_start,
        case when returns_to_start and gap_s is null
             then sqrt(pow(x_end_m - x_start_m, 2) + pow(y_end_m - y_start_m, 2)) end as closure_m,
        case when returns_to_start and gap_s is null
             then sqrt(pow(x_end_m - x_start_m, 2) + pow(y_end_m - y_start_m, 2)) / walked_distance_m end as closure_rel,
        case when returns_to_start and gap_s is null then degrees(heading_last_rad - heading_first_rad) end as turn_deg,
        case when returns_to_start and gap_s is not null
             then printf('the heading is unknown for %.2f s before the step at t = %.2f s (dropped samples inside a turn '
                         || 'or longer than [heading] unknown_gap_s, or no gyro there): no closure or turn', gap_s, gap_step_s)
             when returns_to_start is null
             then 'the manifest does not say whether the walk returns to its start '
                  || '(set returns_to_start = yes in segments.csv or recordings.csv for out-and-back or loop walks)'
             when not returns_to_start
             then 'the walk does not return to its start (manifest returns_to_start = no): its end point is no error'
        end as reason
    from ends
    order by recording_id, segment_id
)
select * from final
