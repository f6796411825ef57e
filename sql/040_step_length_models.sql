-- Step-length models Δs = K·p^q (eq. 13), one per calibration group, pattern and exponent.
-- K = Σ_i s_i / Σ_i Σ_k p_j(k_i)^q (eq. 14, generalised to walks of unequal length);
-- in-sample error ε = Σ_i |ŝ_i − s_i| / Σ_i s_i (eq. 16; equals the chapter's form for equal s_i);
-- leave-one-walk-out: walk i is predicted with K fitted on the other walks of its group.
-- Errors are fractions. Models are ranked by the leave-one-out error (ties: in-sample error).
-- Only calibration walks (step_length_walks.calibration) fit K and rank the models.
with walks as (
    select * from step_length_walks where calibration
),
excluded as (
    select calibration_group, pattern, q, count(*) as n_walks_excluded
    from step_length_walks where not calibration
    group by calibration_group, pattern, q
),
totals as (
    select calibration_group, pattern, q,
           sum(walked_distance_m) as total_m,
           sum(sum_pq) as total_pq,
           count(*) as n_walks
    from walks
    group by calibration_group, pattern, q
),
per_walk as (
    select
        w.calibration_group, w.pattern, w.q, w.walked_distance_m,
        t.total_m / t.total_pq * w.sum_pq as estimated_m,                       -- eq. 15
        case when t.n_walks > 1 and t.total_pq - w.sum_pq > 0
             then (t.total_m - w.walked_distance_m) / (t.total_pq - w.sum_pq) * w.sum_pq
        end as estimated_m_loo
    from walks w
    join totals t using (calibration_group, pattern, q)
),
errors as (
    select calibration_group, pattern, q,
           sum(abs(estimated_m - walked_distance_m)) / sum(walked_distance_m) as rel_error_in_sample,   -- eq. 16
           case when count(estimated_m_loo) = count(*)
                then sum(abs(estimated_m_loo - walked_distance_m)) / sum(walked_distance_m)
           end as rel_error_loo,
           avg(abs(estimated_m_loo - walked_distance_m) / walked_distance_m) as mean_rel_error_loo
    from per_walk
    group by calibration_group, pattern, q
),
final as (
    select
        t.calibration_group,
        t.pattern,
        t.q,
        t.total_m / t.total_pq as K,                                            -- eq. 14
        e.rel_error_in_sample,
        e.rel_error_loo,
        e.mean_rel_error_loo,
        t.n_walks,
        coalesce(x.n_walks_excluded, 0) as n_walks_excluded,
        t.total_m,
        rank() over (partition by t.calibration_group
                     order by e.rel_error_loo asc nulls last, e.rel_error_in_sample asc, t.pattern, t.q desc) as rank
    from totals t
    join errors e using (calibration_group, pattern, q)
    left join excluded x using (calibration_group, pattern, q)
    order by t.calibration_group, rank
)
select * from final
