-- PDR track of every recording with a gyro (eq. 19): x_k = x_{k-1} + Δs_k cos ψ̄_k,
-- y_k = y_{k-1} + Δs_k sin ψ̄_k, from x0_m, y0_m. Δs_k = K·p^q of the best leave-one-out model
-- (rank 1) of the recording's calibration group, or of the best model over all groups when the
-- recording's group has none. Only the steps of pdr_steps (walking, 4.4) move the track.
-- ψ̄_k (rad) is the step-averaged heading of eq. 18 (steps.heading_rad).
with recs as (
    select recording_id, coalesce(calibration_group, 'all') as calibration_group,
           coalesce(x0_m, 0) as x0_m, coalesce(y0_m, 0) as y0_m
    from recordings
    where status = 'ok'
),
best as (
    select calibration_group, pattern, q, K
    from step_length_models
    where rank = 1 and K is not null
),
fallback as (
    select pattern, q, K from step_length_models
    where K is not null
    order by rel_error_loo asc nulls last, rel_error_in_sample asc
    limit 1
),
model as (
    select r.recording_id, r.x0_m, r.y0_m,
           coalesce(b.pattern, f.pattern) as pattern,
           coalesce(b.q, f.q) as q,
           coalesce(b.K, f.K) as K
    from recs r
    left join best b using (calibration_group)
    cross join fallback f
),
step_lengths as (
    select
        s.recording_id, s.step_index, s.t_start_s, s.t_end_s, s.heading_rad, m.x0_m, m.y0_m, m.pattern, m.q,
        m.K * pow(case m.pattern when 'p1' then s.p1 when 'p2' then s.p2 when 'p3' then s.p3
                                 when 'p4' then s.p4 when 'p5' then s.p5 else s.p6 end, m.q) as step_length_m  -- eq. 13
    from pdr_steps s
    join model m using (recording_id)
    where s.heading_rad is not null
),
final as (
    select
        recording_id,
        step_index,
        t_end_s as t_s,
        heading_rad,
        step_length_m,
        x0_m + sum(step_length_m * cos(heading_rad)) over w as x_m,   -- eq. 19
        y0_m + sum(step_length_m * sin(heading_rad)) over w as y_m,   -- eq. 19
        pattern as model_pattern,
        q as model_q
    from step_lengths
    window w as (partition by recording_id order by step_index rows between unbounded preceding and current row)
    order by recording_id, step_index
)
select * from final
