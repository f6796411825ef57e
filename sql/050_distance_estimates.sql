-- Distance estimate of every walk of known length with every model (eq. 15), in-sample and
-- leave-one-walk-out (K fitted without the walk it predicts: the honest figure). Metres.
-- K comes from the calibration walks; a walk left out of calibration (too many dropped packets)
-- is predicted out of sample by that K, so its estimated_m_loo equals its estimated_m.
-- A walk with no detected step (step_length_walks.sum_pq NULL) or in a group without a
-- calibration walk stays, with NULL estimates and the reason.
with walks as (
    select * from step_length_walks
),
totals as (
    select calibration_group, pattern, q,
           sum(walked_distance_m) as total_m, sum(sum_pq) as total_pq, count(*) as n_walks
    from walks
    where calibration
    group by calibration_group, pattern, q
),
final as (
    select
        w.recording_id,
        w.segment_id,
        w.calibration_group,
        w.pattern,
        w.q,
        w.n_steps,
        w.walked_distance_m as true_m,
        t.total_m / t.total_pq * w.sum_pq as estimated_m,                       -- eq. 15
        case when not w.calibration then t.total_m / t.total_pq * w.sum_pq
             when t.n_walks > 1 and t.total_pq - w.sum_pq > 0
             then (t.total_m - w.walked_distance_m) / (t.total_pq - w.sum_pq) * w.sum_pq
        end as estimated_m_loo,
        w.calibration,
        w.missing_fraction,
        m.rank,
        coalesce(w.reason, case when t.total_pq is null then 'no calibration walk in the group' end) as reason
    from walks w
    left join totals t using (calibration_group, pattern, q)
    left join step_length_models m using (calibration_group, pattern, q)
    order by w.recording_id, w.segment_id, m.rank nulls last, w.pattern, w.q desc
)
select * from final
