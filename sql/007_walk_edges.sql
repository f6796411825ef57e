-- Steps that continue a PDR interval's rhythm past its edges (recordings without labels).
-- The classifier's windows are $window_s long, so the last seconds of a walk can fall into a
-- window that is mostly standing (newuser4 N12: an IPOL walk classified walking to 20.0 s but
-- walked to 22.9 s lost 7 of its 36 steps from PDR). One row per PDR interval and side
-- ('end': after it, 'start': before it) past which at least one step continues the rhythm:
-- going outwards from the interval, each step's start lies within 0.5-1.5 step periods of the
-- start of its neighbour towards the interval (the nearest whole number of periods is 1: neither a
-- skipped step, 2, nor a split one, 0), its midpoint lies within $window_s of the edge and in no
-- PDR interval. period_s is the median start-to-start interval of the interval's own steps (s).
-- The continued steps are kept for PDR (kept, in pdr_steps) only when
--   * no continued step lies in an interval of another motion mode: each lies in an interval of
--     one of [classify] still_modes (stationary) or in none (rejected windows); a walk that turns
--     into running at a similar cadence is not taken for walking, and
--   * the continuation ends in a stop inside the window: after its outermost step no step starts
--     for at least two step periods (a stride without a step; until the end, or from the start,
--     of the classified span when no step follows).
-- Otherwise reason says why they are not kept, and a continuation into a still mode or into no
-- interval that is dropped is a warning in recordings.warnings (pipeline.set_stages).
-- Times in s on the recording's clock.
with pdr_intervals as (
    select recording_id, interval_index, start_s, end_s
    from motion_intervals
    where list_contains($pdr_modes, label)
),
span as (
    -- the classified span of each recording (s): from its first window's start to its last's end
    select recording_id, min(window_start_s) as span_start_s, max(window_end_s) as span_end_s
    from window_predictions
    where scheme = 'applied' and model = $model
    group by recording_id
),
seq as (
    select recording_id, step_index, t_start_s, t_end_s, (t_start_s + t_end_s) / 2 as mid_s,
           (lag(t_start_s) over w + lag(t_end_s) over w) / 2 as prev_mid_s,
           t_start_s - lag(t_start_s) over w as gap_prev_s,
           lead(t_start_s) over w - t_start_s as gap_next_s,
           lag(t_end_s) over w as prev_end_s,
           lead(t_start_s) over w as next_start_s
    from steps
    window w as (partition by recording_id order by step_index)
),
in_pdr as (
    select distinct q.recording_id, q.step_index
    from seq q
    join pdr_intervals i on i.recording_id = q.recording_id and q.mid_s >= i.start_s and q.mid_s < i.end_s
),
rhythm as (
    -- the interval's step period: median interval between consecutive steps both inside it (s)
    select i.recording_id, i.interval_index, median(q.gap_prev_s) as period_s
    from pdr_intervals i
    join seq q on q.recording_id = i.recording_id and q.mid_s >= i.start_s and q.mid_s < i.end_s
    where q.prev_mid_s >= i.start_s
    group by i.recording_id, i.interval_index
),
sides as (
    -- the steps beyond each edge (up to two windows out), in outward order `ord`; gap_in_s: the
    -- start-to-start interval to the neighbour towards the interval; quiet_s: how long no step
    -- starts beyond this one (to the next step's start, or to the span's end / from its start)
    select i.recording_id, i.interval_index, 'end' as side, i.end_s as edge_s, r.period_s,
           q.step_index, q.mid_s, q.step_index as ord, q.gap_prev_s as gap_in_s,
           coalesce(q.next_start_s, x.span_end_s) - q.t_end_s as quiet_s
    from pdr_intervals i
    join rhythm r using (recording_id, interval_index)
    join span x using (recording_id)
    join seq q on q.recording_id = i.recording_id and q.mid_s >= i.end_s and q.mid_s < i.end_s + 2 * $window_s
    union all
    select i.recording_id, i.interval_index, 'start' as side, i.start_s as edge_s, r.period_s,
           q.step_index, q.mid_s, -q.step_index as ord, q.gap_next_s as gap_in_s,
           q.t_start_s - coalesce(q.prev_end_s, x.span_start_s) as quiet_s
    from pdr_intervals i
    join rhythm r using (recording_id, interval_index)
    join span x using (recording_id)
    join seq q on q.recording_id = i.recording_id and q.mid_s < i.start_s and q.mid_s >= i.start_s - 2 * $window_s
),
marked as (
    select s.*,
           (select arg_max(m.label, m.start_s) from motion_intervals m
            where m.recording_id = s.recording_id and s.mid_s >= m.start_s and s.mid_s < m.end_s) as stretch_label,
           p.step_index is not null as in_pdr,
           coalesce(s.gap_in_s between 0.5 * s.period_s and 1.5 * s.period_s, false) as in_rhythm,
           abs(s.mid_s - s.edge_s) < $window_s as in_window
    from sides s
    left join in_pdr p using (recording_id, step_index)
),
chained as (
    -- a step continues the rhythm when it and every step between it and the interval do
    select *,
           sum(case when in_rhythm and in_window and not in_pdr then 0 else 1 end)
               over (partition by recording_id, interval_index, side order by ord
                     rows between unbounded preceding and current row) as breaks
    from marked
),
edges as (
    select recording_id, interval_index, side,
           any_value(edge_s) as edge_s,
           any_value(period_s) as period_s,
           count(*) as n_steps,
           min(mid_s) as first_mid_s,
           max(mid_s) as last_mid_s,
           arg_max(quiet_s, ord) as quiet_s,
           string_agg(distinct coalesce(stretch_label, 'none'), ',' order by coalesce(stretch_label, 'none'))
               as stretch_labels,
           bool_or(stretch_label is not null and not list_contains($still_modes, stretch_label)) as other_mode
    from chained
    where breaks = 0
    group by recording_id, interval_index, side
),
final as (
    select recording_id, interval_index, side, edge_s, period_s, n_steps::bigint as n_steps,
           first_mid_s, last_mid_s, quiet_s, stretch_labels,
           not other_mode and coalesce(quiet_s >= 2 * period_s, false) as kept,
           case
               when other_mode then 'another motion mode'
               when not coalesce(quiet_s >= 2 * period_s, false) then 'no stop within a window'
           end as reason
    from edges
    order by recording_id, interval_index, side
)
select * from final
