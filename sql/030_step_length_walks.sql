-- One row per walk of known length (segment or whole recording), step pattern p_j and exponent q:
-- the sum over the walk's steps of p_j(k)^q, the inner sum of eq. 14 and eq. 15.
-- Walks with no calibration_group in the manifest form the group 'all' (DESIGN §2). A walk whose
-- raw samples are missing for more than [steps] max_missing_calibration of its duration
-- (segment_quality) has calibration = false: its step patterns are biased by the dropped
-- packets, so it is estimated but neither fits K nor ranks the models (its reason speaks of a
-- clock jump, not of dropped packets, when one hole in the stamps, longest_gap_s, holds at least
-- half of the missing time). Nor does a walk whose step count the cadence check doubts by more than it can resolve (step_cadence: flagged, with
-- |detected − cadence_steps| > count_resolution_steps or periodic motion with no step): its
-- wrong count would set the K of every walk of its group (a sample rate declared 50 Hz for
-- 100 Hz counted 8–20 of 32–39 steps and put the right walks of the group 46–68 % off).
-- Where the walk's true step count is known (step_count_errors), it decides instead of the cadence
-- check: a walk off its true count by more than [steps] max_count_error_calibration of it (and by
-- more than one step) does not calibrate, one counted right does, whatever the cadence's doubt.
-- A walk with no detected step stays (never dropped): one row per pattern and q with sum_pq and
-- the estimates downstream NULL, n_steps 0, calibration false and reason 'no step detected in
-- the walk', so that it counts in step_length_models.n_walks_excluded and step_length_groups.
with judged as (
    select
        g.recording_id,
        g.segment_id,
        g.walked_distance_m,
        coalesce(r.calibration_group, 'all') as calibration_group,
        q.missing_fraction,
        q.longest_gap_s,
        (g.end_s - g.start_s) * q.missing_fraction as missing_s,
        coalesce(q.missing_fraction, 0) <= $max_missing as complete,
        case when e.true_steps is not null
              and abs(e.detected_steps - e.true_steps) > greatest($max_count_error * e.true_steps, 1)
             then printf('%d steps detected of %d true (%+.1f %%), off by more than [steps] '
                         || 'max_count_error_calibration = %.0f %%', e.detected_steps, e.true_steps,
                         100 * e.rel_error, 100 * $max_count_error)
        end as miscount,
        case when e.true_steps is null then c.reason end as doubt
    from segments g
    join recordings r on r.recording_id = g.recording_id and r.status = 'ok'
    left join segment_quality q on q.recording_id = g.recording_id and q.segment_id = g.segment_id
    left join step_count_errors e on e.recording_id = g.recording_id and e.segment_id = g.segment_id
    left join step_cadence c on c.recording_id = g.recording_id and c.segment_id = g.segment_id and c.flagged
     and (abs(c.detected_steps - c.cadence_steps) > c.count_resolution_steps or c.silent_periodic_s > 0)
    where g.walked_distance_m is not null and g.walked_distance_m > 0
),
walks as (
    select *, complete and miscount is null and doubt is null as calibration
    from judged
),
patterns as (
    unpivot (select recording_id, segment_id, step_index, p1, p2, p3, p4, p5, p6 from step_segments)
    on p1, p2, p3, p4, p5, p6
    into name pattern value p
),
exponents as (
    select * from (values (1.0), (1.0 / 2), (1.0 / 3), (1.0 / 4)) as e(q)
),
forms as (
    select p.pattern, e.q
    from (values ('p1'), ('p2'), ('p3'), ('p4'), ('p5'), ('p6')) as p(pattern)
    cross join exponents e
),
stepped as (
    select distinct recording_id, segment_id from step_segments
),
sums as (
    select
        pt.recording_id,
        pt.segment_id,
        pt.pattern,
        e.q,
        sum(pow(pt.p, e.q)) as sum_pq,          -- sum_k p_j(k)^q over the walk's steps
        count(*) as n_steps
    from patterns pt
    cross join exponents e
    where pt.p is not null and pt.p >= 0 and isfinite(pt.p)
    group by pt.recording_id, pt.segment_id, pt.pattern, e.q
),
with_steps as (
    select
        w.calibration_group,
        w.recording_id,
        w.segment_id,
        s.pattern,
        s.q,
        w.walked_distance_m,
        s.sum_pq,
        s.n_steps,
        w.missing_fraction,
        w.calibration,
        case when not w.complete and w.longest_gap_s >= 0.5 * w.missing_s
             then 'the time stamps jump ' || round(w.longest_gap_s, 1)::varchar
                  || ' s forward inside the walk (a clock jump, a pause, or a stretch of samples lost): '
                  || round(100 * w.missing_fraction, 1)::varchar
                  || ' % of its span has no samples, above [steps] max_missing_calibration = '
                  || round(100 * $max_missing, 1)::varchar || ' %: estimated, not calibrating'
             when not w.complete
             then 'raw samples missing for ' || round(100 * w.missing_fraction, 1)::varchar
                  || ' % of the walk (dropped packets), above [steps] max_missing_calibration = '
                  || round(100 * $max_missing, 1)::varchar || ' %: estimated, not calibrating'
             when w.miscount is not null
             then w.miscount || ': estimated, not calibrating'
             when w.doubt is not null
             then 'doubtful step count (step_cadence: ' || w.doubt || '): estimated, not calibrating'
        end as reason
    from walks w
    join sums s using (recording_id, segment_id)
    where s.sum_pq > 0
),
without_steps as (
    select
        w.calibration_group,
        w.recording_id,
        w.segment_id,
        f.pattern,
        f.q,
        w.walked_distance_m,
        null::double as sum_pq,
        0::bigint as n_steps,
        w.missing_fraction,
        false as calibration,
        'no step detected in the walk' as reason
    from walks w
    cross join forms f
    anti join stepped x using (recording_id, segment_id)
),
final as (
    select * from with_steps
    union all
    select * from without_steps
)
select * from final
