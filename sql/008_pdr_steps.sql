-- The steps that feed step counts, step-length models, distances and tracks (4.4: walking
-- enables PDR). mode_source says why a step is kept:
--   'labels'       the recording has labels (activity or labelled segments): every step is kept,
--                  the segments say what each stretch is;
--   'classifier'   no labels: only steps whose midpoint lies in a motion_intervals interval of a
--                  mode listed in [classify] pdr_modes, and those that continue such an
--                  interval's rhythm past its edge up to a stop (walk_edges.kept);
--   'unclassified' no labels and no applied prediction (nothing labelled to train on): every
--                  step is kept, as without classification.
-- stretch_label says what the step's stretch is labelled (or classified) as: a step kept in a
-- stretch labelled stationary contradicts its label, and steps.md lists such steps.
with recs as (
    select
        l.recording_id,
        l.has_labels,
        exists (select 1 from window_predictions p
                where p.recording_id = l.recording_id and p.scheme = 'applied' and p.model = $model)
            as classified
    from recording_labels l
),
pdr_intervals as (
    select recording_id, start_s, end_s
    from motion_intervals
    where list_contains($pdr_modes, label)
),
tagged as (
    select
        s.*,
        case when r.has_labels then 'labels' when r.classified then 'classifier' else 'unclassified' end
            as mode_source
    from steps s
    join recs r using (recording_id)
),
stretch as (
    -- what the step's stretch is: the label of the shortest labelled segment holding its midpoint,
    -- else the recording's activity (with labels), or the applied mode (classified)
    select
        t.recording_id, t.step_index,
        case
            when t.mode_source = 'labels' then coalesce(
                (select arg_min(g.label, g.end_s - g.start_s) from segments g
                 where g.recording_id = t.recording_id and g.label is not null
                   and (t.t_start_s + t.t_end_s) / 2 >= g.start_s and (t.t_start_s + t.t_end_s) / 2 < g.end_s),
                (select any_value(d.activity) from recordings d where d.recording_id = t.recording_id))
            when t.mode_source = 'classifier' then
                (select any_value(m.label) from motion_intervals m
                 where m.recording_id = t.recording_id
                   and (t.t_start_s + t.t_end_s) / 2 >= m.start_s and (t.t_start_s + t.t_end_s) / 2 < m.end_s)
        end as stretch_label
    from tagged t
),
final as (
    select t.*, x.stretch_label, list_contains($pdr_modes, x.stretch_label) as stretch_is_pdr_mode
    from tagged t
    join stretch x using (recording_id, step_index)
    where t.mode_source <> 'classifier'
       or exists (select 1 from pdr_intervals i
                  where i.recording_id = t.recording_id
                    and (t.t_start_s + t.t_end_s) / 2 >= i.start_s
                    and (t.t_start_s + t.t_end_s) / 2 < i.end_s)
       or exists (select 1 from walk_edges e
                  where e.recording_id = t.recording_id and e.kept
                    and (t.t_start_s + t.t_end_s) / 2 between e.first_mid_s and e.last_mid_s)
    order by recording_id, step_index
)
select * from final
