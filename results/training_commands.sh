#!/usr/bin/env bash
# The exact commands behind results/ (2-core shared CPU, torch 2.13 CPU, one torch thread).
# Run dirs were $RUNS/<name>; the PPO Follow-v0, residual seed-0 and FollowRandom residual models (with their normalisation),
# configs and evaluation logs are copied in results/training_runs/. Benchmarks were re-run on a quieter machine.
# Wall times below were measured with 3 other agents sharing the 2 cores.
set -euo pipefail
RUNS=${RUNS:-runs}

# 1. PPO on the thesis follower, hover band 0.3 (1.5M steps, 416 s)
uavpe train --algo ppo --env UAVPerception/Follow-v0 --timesteps 1500000 --seed 0 \
    --eval-freq 50000 --eval-episodes 3 --set checkpoint_freq=500000 --out "$RUNS/ppo_follow_s0"

# 2. PPO on the randomized follower under model mismatch, with the body-rate/speed shaping (1.5M steps, 704 s)
uavpe train --algo ppo --env UAVPerception/FollowRandom-v0 --timesteps 1500000 --seed 0 \
    --eval-freq 50000 --eval-episodes 5 --set env.constraint_penalty=1.0 --out "$RUNS/ppo_followrandom_s0"

# 3. SAC on the thesis follower, hover band 0.3 (80k steps)
uavpe train --algo sac --env UAVPerception/Follow-v0 --timesteps 80000 --seed 0 \
    --eval-freq 10000 --eval-episodes 1 --out "$RUNS/sac_follow_s0"

# 4. Residual SAC on the NMPC, randomized obstacles + mismatch (36k steps, 2 NMPC workers, 1385 s)
uavpe train --algo sac --residual --base nmpc --env UAVPerception/FollowObstaclesRandom-v0 --timesteps 36000 \
    --seed 0 --eval-freq 12000 --eval-episodes 2 --out "$RUNS/res_sac_fobsr_s0"

# 5. The same residual run with seed 1 (912 s)
uavpe train --algo sac --residual --base nmpc --env UAVPerception/FollowObstaclesRandom-v0 --timesteps 36000 \
    --seed 1 --eval-freq 12000 --eval-episodes 2 --out "$RUNS/res_sac_fobsr_s1"

# 6. Residual SAC on the NMPC under mismatch, this session's recipe (ENV_OVERRIDES[("sac", "residual")]: disturbance
#    estimate in the observation, zero-initialised actor, policy warm-up 5k, critic-only to 15k, actor at 0.1x lr),
#    one in-process env each, both runs side by side on the 2 cores (250k steps in 59 min each)
uavpe train --algo sac --residual --env UAVPerception/FollowRandom-v0 --timesteps 400000 --seed 0 \
    --eval-freq 10000 --eval-episodes 3 --set env.n_envs=1 --set residual.scale=0.03 \
    --set residual.correction_penalty=0.0 --set checkpoint_freq=25000 --out "$RUNS/resA_s0"   # stopped at 250k
# 7. The same with the training-only correction penalty 1.0 mean(c^2)
uavpe train --algo sac --residual --env UAVPerception/FollowRandom-v0 --timesteps 400000 --seed 0 \
    --eval-freq 10000 --eval-episodes 3 --set env.n_envs=1 --set residual.scale=0.03 \
    --set residual.correction_penalty=1.0 --set checkpoint_freq=25000 --out "$RUNS/resB_s0"   # stopped at 250k

# 8. Fine-tuning item 6's 250k checkpoint with the violation penalty (2 per violated obstacle/speed/body-rate bound and
#    step; training only), 100k steps (41 min, one core)
uavpe train --algo sac --residual --env UAVPerception/FollowRandom-v0 --timesteps 100000 --seed 0 \
    --eval-freq 10000 --eval-episodes 3 --set env.n_envs=1 --set residual.violation_penalty=2.0 \
    --set checkpoint_freq=25000 --init-model "$RUNS/resA_s0/checkpoints/model_250000_steps.zip" --out "$RUNS/resC_ft_s0"
# 8b. The same agents with the correction shield at evaluation only (config copy, shield_margin 0.25 m)
mkdir -p "$RUNS/resC_ft_s0_shield" && cp -r "$RUNS/resC_ft_s0"/{checkpoints,best_model.zip,best_vecnormalize.pkl} \
    "$RUNS/resC_ft_s0_shield/"
python -c "import json,sys; c=json.load(open(sys.argv[1])); c['residual']['shield_margin']=0.25; \
json.dump(c, open(sys.argv[2], 'w'), indent=2, sort_keys=True)" "$RUNS/resC_ft_s0/config.json" \
    "$RUNS/resC_ft_s0_shield/config.json"
# 9. Training with the shield on: 60k steps from item 8's 75k checkpoint (13 min), then 100k more (seed 1 for the new
#    exploration and scenario order)
uavpe train --algo sac --residual --env UAVPerception/FollowRandom-v0 --timesteps 60000 --seed 0 \
    --eval-freq 10000 --eval-episodes 3 --set env.n_envs=1 --set residual.violation_penalty=2.0 \
    --set residual.shield_margin=0.25 --set checkpoint_freq=20000 \
    --init-model "$RUNS/resC_ft_s0/checkpoints/model_75000_steps.zip" --out "$RUNS/resD_shield_s0"
uavpe train --algo sac --residual --env UAVPerception/FollowRandom-v0 --timesteps 100000 --seed 1 \
    --eval-freq 10000 --eval-episodes 3 --set env.n_envs=1 --set residual.violation_penalty=2.0 \
    --set residual.shield_margin=0.25 --set checkpoint_freq=25000 \
    --init-model "$RUNS/resD_shield_s0/final_model.zip" --out "$RUNS/resE_shield_s1"
# 10. Residual SAC with the shield on the trajectory-tracking task under mismatch, from the NMPC (zero correction)
uavpe train --algo sac --residual --env UAVPerception/TrackTrajectoryRandom-v0 --timesteps 150000 --seed 0 \
    --eval-freq 10000 --eval-episodes 3 --set env.n_envs=1 --set residual.violation_penalty=2.0 \
    --set residual.shield_margin=0.25 --set checkpoint_freq=25000 --out "$RUNS/res_tt_s0"
# 11. An on-policy residual: PPO with the shield, the violation penalty and the disturbance estimate, 2 worker
#     processes; stopped at 275k steps (27 min) for time, its best evaluation (250k) benchmarked
uavpe train --algo ppo --residual --env UAVPerception/FollowRandom-v0 --timesteps 500000 --seed 0 \
    --eval-freq 25000 --eval-episodes 3 --set residual.shield_margin=0.25 --set residual.disturbance=true \
    --set residual.violation_penalty=2.0 --set checkpoint_freq=50000 --out "$RUNS/ppo_res_shield_s0"
# 12. Residual SAC with the shield on the offset-free NMPC (--base nmpc_offset_free: NMPCConfig(disturbance_observer=True)),
#     from the base (zero correction), 100k steps each (24 min each, the two side by side on the 2 cores)
uavpe train --algo sac --residual --base nmpc_offset_free --env UAVPerception/FollowRandom-v0 --timesteps 100000 \
    --seed 0 --eval-freq 10000 --eval-episodes 3 --set env.n_envs=1 --set residual.violation_penalty=2.0 \
    --set residual.shield_margin=0.25 --set checkpoint_freq=25000 --out "$RUNS/res_of_fr_s0"
uavpe train --algo sac --residual --base nmpc_offset_free --env UAVPerception/TrackTrajectoryRandom-v0 \
    --timesteps 100000 --seed 0 --eval-freq 10000 --eval-episodes 3 --set env.n_envs=1 \
    --set residual.violation_penalty=2.0 --set residual.shield_margin=0.25 --set checkpoint_freq=25000 \
    --out "$RUNS/res_of_tt_s0"
# 13. The FollowRandom run of item 12 with training seeds 1, 2 and 3 (seeds 2 and 3 side by side)
for seed in 1 2 3; do
uavpe train --algo sac --residual --base nmpc_offset_free --env UAVPerception/FollowRandom-v0 --timesteps 100000 \
    --seed $seed --eval-freq 10000 --eval-episodes 3 --set env.n_envs=1 --set residual.violation_penalty=2.0 \
    --set residual.shield_margin=0.25 --set checkpoint_freq=25000 --out "$RUNS/res_of_fr_s$seed"
done
# 14. The follower weights with w_tgt = 40 for the offset-free NMPC (controllers.weights.follower_view), chosen on held-out
#     FollowRandom-v0 seeds 100-119 (none of the benchmark's 0-49), then the item-12 recipe on that base
#     (--base nmpc_offset_free_view), training seeds 0-3, two side by side (26-29 min each)
python bench/weight_sweep.py
for seed in 0 1 2 3; do
uavpe train --algo sac --residual --base nmpc_offset_free_view --env UAVPerception/FollowRandom-v0 --timesteps 100000 \
    --seed $seed --eval-freq 10000 --eval-episodes 3 --set env.n_envs=1 --set residual.violation_penalty=2.0 \
    --set residual.shield_margin=0.25 --set checkpoint_freq=25000 --out "$RUNS/res_ofv_fr_s$seed"
done
# 15. Item 12's TrackTrajectoryRandom-v0 run with the training-only correction penalty 0.5 mean(c^2) (27 min)
uavpe train --algo sac --residual --base nmpc_offset_free --env UAVPerception/TrackTrajectoryRandom-v0 \
    --timesteps 100000 --seed 0 --eval-freq 10000 --eval-episodes 3 --set env.n_envs=1 \
    --set residual.violation_penalty=2.0 --set residual.shield_margin=0.25 --set residual.correction_penalty=0.5 \
    --set checkpoint_freq=25000 --out "$RUNS/res_of_tt_cp_s0"
# Benchmarks (scenario seeds 0..9, 0..19 for FollowRandom; the same layouts, perturbations and wind for every policy)
uavpe benchmark --policy nmpc --policy geometric \
    --policy residual_sac_best="$RUNS/res_sac_fobsr_s0/best_model.zip" \
    --policy residual_sac_final="$RUNS/res_sac_fobsr_s0/final_model.zip" \
    --env UAVPerception/FollowObstaclesRandom-v0 --seeds 0:10 --out results/follow_obstacles_random \
    --run residual_sac_s0="$RUNS/res_sac_fobsr_s0" --run residual_sac_s1="$RUNS/res_sac_fobsr_s1"
# seed 1's agents on the same scenarios, appended to the same episodes.csv and re-aggregated
uavpe benchmark --policy residual_sac_s1_best="$RUNS/res_sac_fobsr_s1/best_model.zip" \
    --policy residual_sac_s1_final="$RUNS/res_sac_fobsr_s1/final_model.zip" \
    --env UAVPerception/FollowObstaclesRandom-v0 --seeds 0:10 --out "$RUNS/bench_s1"
tail -n +2 "$RUNS/bench_s1/episodes.csv" >> results/follow_obstacles_random/episodes.csv
uavpe report --episodes results/follow_obstacles_random/episodes.csv --out results/follow_obstacles_random \
    --title "FollowObstaclesRandom-v0 (1-4 crossing obstacles + model mismatch, wind, noise): NMPC vs residual SAC"
uavpe benchmark --policy nmpc --policy geometric --policy ppo="$RUNS/ppo_followrandom_s0/best_model.zip" \
    --policy residual_last="$RUNS/resA_s0/checkpoints/model_250000_steps.zip" \
    --policy residual_penalty_best="$RUNS/resB_s0/best_model.zip" \
    --policy residual_vp_best="$RUNS/resC_ft_s0/best_model.zip" --policy residual_vp_final="$RUNS/resC_ft_s0/final_model.zip" \
    --policy residual_vp_shield_best="$RUNS/resC_ft_s0_shield/best_model.zip" \
    --env UAVPerception/FollowRandom-v0 --seeds 0:20 --out results/follow_random \
    --run ppo="$RUNS/ppo_followrandom_s0" --run residual="$RUNS/resA_s0" --run residual_penalty="$RUNS/resB_s0" \
    --run residual_vp="$RUNS/resC_ft_s0"
# the shield-trained runs on the same seeds, appended to the same episodes.csv and re-aggregated (below)
uavpe benchmark --policy residual_shield_trained_best="$RUNS/resD_shield_s0/best_model.zip" \
    --policy residual_shield_trained_final="$RUNS/resD_shield_s0/final_model.zip" \
    --policy residual_shield_cont_best="$RUNS/resE_shield_s1/best_model.zip" \
    --policy residual_shield_cont_final="$RUNS/resE_shield_s1/final_model.zip" \
    --policy residual_ppo_shield_best="$RUNS/ppo_res_shield_s0/best_model.zip" \
    --env UAVPerception/FollowRandom-v0 --seeds 0:20 --out "$RUNS/bench_shield_trained"
tail -n +2 "$RUNS/bench_shield_trained/episodes.csv" >> results/follow_random/episodes.csv
uavpe benchmark --policy nmpc --policy geometric --policy residual_shield_best="$RUNS/res_tt_s0/best_model.zip" \
    --policy residual_shield_final="$RUNS/res_tt_s0/final_model.zip" --env UAVPerception/TrackTrajectoryRandom-v0 \
    --seeds 0:20 --out results/track_trajectory_random --run residual_shield="$RUNS/res_tt_s0"
uavpe report --episodes results/track_trajectory_random/episodes.csv --out results/track_trajectory_random --title \
    "TrackTrajectoryRandom-v0 (randomized tracking + model mismatch, wind, noise): NMPC vs residual SAC with the shield, geometric; scenario seeds 0-19"
# Follow-v0 is deterministic (no randomization, no mismatch): one seed is the whole scenario.
uavpe benchmark --policy nmpc --policy geometric --policy hover --policy ppo="$RUNS/ppo_follow_s0/best_model.zip" \
    --policy sac="$RUNS/sac_follow_s0/best_model.zip" --env UAVPerception/Follow-v0 --seeds 0 \
    --out results/follow --run ppo="$RUNS/ppo_follow_s0" --run sac="$RUNS/sac_follow_s0"
uavpe report --episodes results/follow/episodes.csv --out results/follow \
    --title "Follow-v0 (thesis follower, section 5.2.1; deterministic: one episode per policy)"
uavpe report --episodes results/follow_random/episodes.csv --out results/follow_random --title \
    "FollowRandom-v0 (randomized follower + model mismatch, wind, noise): NMPC vs residual SAC/PPO (with and without the correction shield), PPO, geometric; scenario seeds 0-19"
# The offset-free NMPC and the residual agents on it (results/offset_free/; the thesis NMPC re-run in the same benchmark).
# Run here in parts on the same seeds and merged with uavpe report (the episodes are deterministic; compute_ms is not)
uavpe benchmark --policy nmpc --policy nmpc_offset_free \
    --policy residual_shield_trained_best=results/training_runs/res_sac_fr_shield_s0/best_model.zip \
    --policy residual_of_best="$RUNS/res_of_fr_s0/best_model.zip" --policy residual_of_final="$RUNS/res_of_fr_s0/final_model.zip" \
    --policy residual_of_s1_best="$RUNS/res_of_fr_s1/best_model.zip" \
    --policy residual_of_s1_final="$RUNS/res_of_fr_s1/final_model.zip" \
    --policy residual_of_s2_best="$RUNS/res_of_fr_s2/best_model.zip" \
    --policy residual_of_s2_final="$RUNS/res_of_fr_s2/final_model.zip" \
    --policy residual_of_s3_best="$RUNS/res_of_fr_s3/best_model.zip" \
    --policy residual_of_s3_final="$RUNS/res_of_fr_s3/final_model.zip" \
    --env UAVPerception/FollowRandom-v0 --seeds 0:20 --out results/offset_free/follow_random
# the four training seeds as one policy each (the per-scenario mean of the runs), against nmpc and against the base
POOLS=(--pool residual_of_final_seeds0-3=residual_of_final,residual_of_s1_final,residual_of_s2_final,residual_of_s3_final
       --pool residual_of_best_seeds0-3=residual_of_best,residual_of_s1_best,residual_of_s2_best,residual_of_s3_best)
uavpe report --episodes results/offset_free/follow_random/episodes.csv --out results/offset_free/follow_random "${POOLS[@]}"
uavpe report --episodes results/offset_free/follow_random/episodes.csv --out /tmp/vs_base --reference nmpc_offset_free \
    "${POOLS[@]}"
uavpe benchmark --policy nmpc --policy nmpc_offset_free --policy residual_of_best="$RUNS/res_of_tt_s0/best_model.zip" \
    --policy residual_of_final="$RUNS/res_of_tt_s0/final_model.zip" \
    --policy residual_of_cp_best="$RUNS/res_of_tt_cp_s0/best_model.zip" \
    --policy residual_of_cp_final="$RUNS/res_of_tt_cp_s0/final_model.zip" --env UAVPerception/TrackTrajectoryRandom-v0 \
    --seeds 0:20 --out results/offset_free/track_trajectory_random
uavpe benchmark --policy nmpc --policy nmpc_offset_free --env UAVPerception/FollowObstaclesRandom-v0 --seeds 0:10 \
    --out results/offset_free/follow_obstacles_random
# (the summaries' titles: uavpe report --episodes results/offset_free/<env>/episodes.csv --out results/offset_free/<env> --title ...)
# Why the correction belongs in the model, not on the action: a disturbance-observer feedforward on the NMPC's action
python bench/action_feedforward.py
# The view weights (item 14): every NMPC and residual agent on FollowRandom-v0 seeds 0-49 (results/view_weights/follow_random;
# run here in parts on the same seeds, with 1-3 other jobs on the cores, merged into one episodes.csv, policy labels as below)
uavpe benchmark --policy nmpc --policy nmpc_offset_free --policy nmpc_offset_free_view \
    --policy residual_of_final="$RUNS/res_of_fr_s0/final_model.zip" --policy residual_of_best="$RUNS/res_of_fr_s0/best_model.zip" \
    --policy residual_of_s1_final="$RUNS/res_of_fr_s1/final_model.zip" --policy residual_of_s1_best="$RUNS/res_of_fr_s1/best_model.zip" \
    --policy residual_of_s2_final="$RUNS/res_of_fr_s2/final_model.zip" --policy residual_of_s2_best="$RUNS/res_of_fr_s2/best_model.zip" \
    --policy residual_of_s3_final="$RUNS/res_of_fr_s3/final_model.zip" --policy residual_of_s3_best="$RUNS/res_of_fr_s3/best_model.zip" \
    --policy residual_ofv_s0_final="$RUNS/res_ofv_fr_s0/final_model.zip" --policy residual_ofv_s0_best="$RUNS/res_ofv_fr_s0/best_model.zip" \
    --policy residual_ofv_s1_final="$RUNS/res_ofv_fr_s1/final_model.zip" --policy residual_ofv_s1_best="$RUNS/res_ofv_fr_s1/best_model.zip" \
    --policy residual_ofv_s2_final="$RUNS/res_ofv_fr_s2/final_model.zip" --policy residual_ofv_s2_best="$RUNS/res_ofv_fr_s2/best_model.zip" \
    --policy residual_ofv_s3_final="$RUNS/res_ofv_fr_s3/final_model.zip" --policy residual_ofv_s3_best="$RUNS/res_ofv_fr_s3/best_model.zip" \
    --env UAVPerception/FollowRandom-v0 --seeds 0:50 --out results/view_weights/follow_random
POOLS_50=(--pool residual_of_final_seeds0-3=residual_of_final,residual_of_s1_final,residual_of_s2_final,residual_of_s3_final
          --pool residual_of_best_seeds0-3=residual_of_best,residual_of_s1_best,residual_of_s2_best,residual_of_s3_best
          --pool residual_ofv_final_seeds0-3=residual_ofv_s0_final,residual_ofv_s1_final,residual_ofv_s2_final,residual_ofv_s3_final
          --pool residual_ofv_best_seeds0-3=residual_ofv_s0_best,residual_ofv_s1_best,residual_ofv_s2_best,residual_ofv_s3_best)
uavpe report --episodes results/view_weights/follow_random/episodes.csv --out results/view_weights/follow_random "${POOLS_50[@]}"
uavpe report --episodes results/view_weights/follow_random/episodes.csv --out results/view_weights/follow_random/vs_base \
    --reference nmpc_offset_free_view "${POOLS_50[@]}"
uavpe benchmark --policy nmpc --policy nmpc_offset_free --policy nmpc_offset_free_view \
    --env UAVPerception/FollowObstaclesRandom-v0 --seeds 0:10 --out results/view_weights/follow_obstacles_random
# The tilt limit (OCPOptions.max_tilt) on the NMPCs and under the committed residual agents' base (results/view_weights/tilt_limit.txt)
python bench/tilt_limit.py
# Held-out scenario seeds 200-249 with this release's code (results/heldout/): the thesis NMPC, the offset-free NMPC with
# the view weights and the residual SAC agents on it (4 training seeds, shown one by one and pooled); run at nice 19
# beside other jobs, so compute_ms is not a speed measurement
R=results/training_runs
uavpe benchmark --policy nmpc --policy nmpc_offset_free_view \
    --policy residual_ofv_s0_best=$R/res_sac_fr_ofv_s0/best_model.zip --policy residual_ofv_s1_best=$R/res_sac_fr_ofv_s1/best_model.zip \
    --policy residual_ofv_s2_best=$R/res_sac_fr_ofv_s2/best_model.zip --policy residual_ofv_s3_best=$R/res_sac_fr_ofv_s3/best_model.zip \
    --env UAVPerception/FollowRandom-v0 --seeds 200:250 --worlds 8 --threads 1 --out results/heldout/follow_random
POOL_HELDOUT=(--pool residual_ofv_best_seeds0-3=residual_ofv_s0_best,residual_ofv_s1_best,residual_ofv_s2_best,residual_ofv_s3_best)
uavpe report --episodes results/heldout/follow_random/episodes.csv --out results/heldout/follow_random "${POOL_HELDOUT[@]}"
uavpe report --episodes results/heldout/follow_random/episodes.csv --out results/heldout/follow_random/vs_base \
    --reference nmpc_offset_free_view "${POOL_HELDOUT[@]}"
uavpe benchmark --policy nmpc --policy nmpc_offset_free_view --env UAVPerception/FollowObstaclesRandom-v0 --seeds 200:250 \
    --worlds 8 --threads 1 --out results/heldout/follow_obstacles_random
# Pure RL under mismatch (issue 14, docs/training.md "Pure RL under mismatch: what made it learn"; results/pure_rl/):
# the lean PPO through the curriculum with the survival reward, one training seed (1000), wall-clock budgets on the
# shared loaded 2-core machine (load 6-8), development seeds 100-199 only (the held-out benchmark was not run: the
# goal was not reached on the development seeds)
P="python -m training.cli train --algo lean_ppo --env UAVPerception/FollowRandom-v0 --timesteps 50000000 --seed 1000 \
   --eval-freq 500000 --eval-episodes 16 --no-progress"
$P --out runs/purerl/main_s1000 --curriculum '{}' --max-seconds 660                                    # 4 minibatches
$P --out runs/purerl/mb16_s1000 --curriculum '{}' --max-seconds 600 --set lean_ppo.num_minibatches=16  # the recipe
$P --out runs/purerl/mb16_scale4_s1000 --curriculum '{"scale": 4.0}' --max-seconds 600 --set lean_ppo.num_minibatches=16
# ablations of the recipe, 420 s each
A="$P --max-seconds 420 --set lean_ppo.num_minibatches=16"
$A --out runs/purerl/abl_nosurvival_s1000 --curriculum '{"survival": false}'
$A --out runs/purerl/abl_flat_s1000 --curriculum '{"stage_steps": [0], "difficulties": [1.0], "penalties": [0.5]}'
$A --out runs/purerl/abl_nohistory_s1000 --curriculum '{}' --set lean_ppo.action_history=0
$A --out runs/purerl/abl_symcritic_s1000 --curriculum '{}' --set lean_ppo.privileged_critic=false
$A --out runs/purerl/abl_nopenalty_s1000 --curriculum '{"penalties": [0.0, 0.0, 0.0, 0.0]}'
# the best variant (no penalty) on a second training seed, 400 s
$P --out runs/purerl/nopenalty_s1001 --seed 1001 --max-seconds 400 --set lean_ppo.num_minibatches=16 \
   --curriculum '{"penalties": [0.0, 0.0, 0.0, 0.0]}'
# the per-step reward terms of hover and of a crashing policy (the root cause)
python results/pure_rl/reward_terms.py
# development evaluation (100 episodes, seeds 100-199, batched) and the learning curves
python results/pure_rl/dev_eval.py hover runs/purerl/main_s1000/best_model.zip runs/purerl/*/final_model.zip --json results/pure_rl/dev_eval.jsonl
python results/pure_rl/plot_curves.py --out results/pure_rl/learning_curves.png recipe=runs/purerl/mb16_s1000 \
    mb4=runs/purerl/main_s1000 scale4=runs/purerl/mb16_scale4_s1000 no_survival=runs/purerl/abl_nosurvival_s1000 \
    no_curriculum=runs/purerl/abl_flat_s1000 no_history=runs/purerl/abl_nohistory_s1000 \
    symmetric_critic=runs/purerl/abl_symcritic_s1000 no_penalty=runs/purerl/abl_nopenalty_s1000 \
    no_penalty_s1001=runs/purerl/nopenalty_s1001
# 30-minute runs of the recipe on four training seeds (2026-12-16 11:38-12:28 UTC; seed 1000 alone with CI and
# the test suite beside it, 1800 s, 24.1M steps; seeds 1001-1003 three at a time on the 2 cores, 1680 s each,
# 14.3-14.5M steps); one thread per run
for s in 1000 1001 1002 1003; do
  OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 $P --seed $s --eval-freq 1000000 --out runs/purerl/mb16_long_s$s \
      --curriculum '{}' --max-seconds 1680 --set lean_ppo.num_minibatches=16
done
python results/pure_rl/dev_eval.py --seeds 100:200 runs/purerl/mb16_long_s100{0,1,2,3}/final_model.zip --json results/pure_rl/dev_eval.jsonl
python results/pure_rl/plot_curves.py --out results/pure_rl/learning_curves_long.png \
    s1000=runs/purerl/mb16_long_s1000 s1001=runs/purerl/mb16_long_s1001 s1002=runs/purerl/mb16_long_s1002 s1003=runs/purerl/mb16_long_s1003

# Pricing the bounds (issue 14; docs/training.md "Pure RL under mismatch: pricing the bounds"; 2026-12-16 13:05-
# UTC, shared 2-core machine, two runs at a time, one thread each). Where the 30-minute runs break the bounds and
# what ends their early episodes (development seeds 100-199), then the 5-minute probes of the excess price
# (warm-started from long_s1000), then each long run fine-tuned under the new price.
python results/pure_rl/violation_profile.py results/pure_rl/run_dirs/long_s100{0,1,2,3}/final_model.zip \
    --json results/pure_rl/violation_profile.jsonl
F="python -m training.cli train --algo lean_ppo --env UAVPerception/FollowRandom-v0 --timesteps 50000000 --no-progress \
   --eval-freq 1000000 --eval-episodes 16 --set lean_ppo.num_minibatches=16"
for c in 2 5; do
  OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 nice -n 10 $F --seed 1000 --max-seconds 300 --out runs/purerl2/probe_c${c}_s1000 \
      --init-model results/pure_rl/run_dirs/long_s1000/final_model.zip --curriculum "{\"stage_steps\": [0], \
      \"difficulties\": [1.0], \"penalties\": [0.5], \"excess_penalties\": [$c], \"actor_delay\": 500000}"
done
CUR='{"stage_steps": [0, 3000000], "difficulties": [1.0, 1.0], "penalties": [0.5, 0.5], "excess_penalties": [2.0, 4.0],
      "proximity_price": 1.0, "actor_delay": 500000}'
for s in 1000 1001 1002 1003; do  # two at a time
  OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 nice -n 10 $F --seed $s --max-seconds 1080 --out runs/purerl2/priced_s$s \
      --init-model results/pure_rl/run_dirs/long_s$s/final_model.zip --curriculum "$CUR"
done
python results/pure_rl/dev_eval.py runs/purerl2/probe_c{2,5}_s1000/final_model.zip --json results/pure_rl/dev_eval.jsonl
python results/pure_rl/dev_eval.py runs/purerl2/priced_s100{0,1,2,3}/final_model.zip --pool priced_pooled \
    --json results/pure_rl/dev_eval.jsonl
R=results/pure_rl/run_dirs  # the run directories above, copied small (config, curriculum, init_model, final model, eval)
python results/pure_rl/violation_profile.py $R/long_s100{0,1,2,3}/final_model.zip $R/probe_c{2,5}_s1000/final_model.zip \
    $R/priced_s100{0,1,2,3}/final_model.zip --json results/pure_rl/violation_profile.jsonl
python results/pure_rl/plot_curves.py --out results/pure_rl/learning_curves_priced.png priced_s1000=$R/priced_s1000 \
    priced_s1001=$R/priced_s1001 priced_s1002=$R/priced_s1002 priced_s1003=$R/priced_s1003 \
    probe_c2=$R/probe_c2_s1000 probe_c5=$R/probe_c5_s1000
# the development seeds met the three goals (pooled), so the held-out benchmark, once (2026-12-16 13:59 UTC):
python -m training.cli benchmark --policy nmpc --policy ppo_priced_s1000=$R/priced_s1000/final_model.zip \
    --policy ppo_priced_s1001=$R/priced_s1001/final_model.zip --policy ppo_priced_s1002=$R/priced_s1002/final_model.zip \
    --policy ppo_priced_s1003=$R/priced_s1003/final_model.zip --env UAVPerception/FollowRandom-v0 --seeds 200:250 \
    --out results/pure_rl/heldout
python results/pure_rl/heldout_goals.py results/pure_rl/heldout/episodes.csv --json results/pure_rl/heldout/goals.json
# Ablations of the fine-tune at equal steps (docs/training.md "Pure RL under mismatch: pricing the bounds", "What was
# measured"; 2026-12-16 14:21-14:30 UTC, two at a time): training seed 1001, the warm start and the step count of
# priced_s1001, without the excess price, then without the proximity price; run directories copied small to
# results/pure_rl/run_dirs/abl_{noexcess,noprox}_fine_s1001
A="python -m training.cli train --algo lean_ppo --env UAVPerception/FollowRandom-v0 --timesteps 5439488 --no-progress \
   --eval-freq 1000000 --eval-episodes 16 --set lean_ppo.num_minibatches=16 --seed 1001 --max-seconds 2400 \
   --init-model results/pure_rl/run_dirs/long_s1001/final_model.zip"
ablate() {  # NAME EXCESS_PENALTIES PROXIMITY_PRICE ACTOR_DELAY: the fine-tune's curriculum with one ingredient changed
  OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 nice -n 10 $A --out runs/abl14/$1_s1001 --curriculum "{\"stage_steps\": [0, 3000000],
    \"difficulties\": [1.0, 1.0], \"penalties\": [0.5, 0.5], \"excess_penalties\": $2, \"proximity_price\": $3, \"actor_delay\": $4}"
}
ablate noexcess "[0.0, 0.0]" 1.0 500000
ablate noprox "[2.0, 4.0]" 0.0 500000
python results/pure_rl/dev_eval.py --seeds 100:200 runs/abl14/noexcess_s1001/final_model.zip runs/abl14/noprox_s1001/final_model.zip \
    --json results/pure_rl/dev_eval.jsonl
# ... then (15:09-15:14 UTC) without the actor delay, and with c = 2 throughout instead of the ramp to 4
ablate nodelay "[2.0, 4.0]" 1.0 0
ablate noramp "[2.0, 2.0]" 1.0 500000
python results/pure_rl/dev_eval.py --seeds 100:200 runs/abl14/nodelay_s1001/final_model.zip runs/abl14/noramp_s1001/final_model.zip \
    --json results/pure_rl/dev_eval.jsonl
# ---- issue 13 sections 3-4, second pass (helper params2, 2026-12-16 13:05-14:50 UTC, load average 6-10) ----
# the headroom of hand-made parameter policies on development seeds 100-115, and its tables
python bench/params_headroom.py --seeds 100:116 --out results/params/headroom.json
python bench/params_headroom.py --report --out results/params/headroom.json
# the NMPC-parameter agent on the goal reward, four training seeds (worlds seeded 1000 + seed + i), 16k env steps
# each, two at a time, one NMPC thread per run
for s in 0 1 2 3; do
  OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 nice -n 10 python -m training.cli train --algo sac --nmpc-params \
      --base nmpc_offset_free_view --env UAVPerception/FollowRandom-v0 --timesteps 16000 --seed $s \
      --set sac.learning_starts=200 --set params.actor_delay=400 --set params.threads=1 --set params.reward=goal \
      --out runs/goal_s$s
  python -m training.cli benchmark --policy params_goal_s$s=runs/goal_s$s --env UAVPerception/FollowRandom-v0 \
      --seeds 108:116 --out runs/eval_params_goal_s$s
done
# their rows appended to the first pass's episodes.csv (nmpc_offset_free_view, nmpc_schedule, params_s0* on the same
# seeds; nmpc_schedule's rows equal the headroom's action 0 on 108-115 to 1e-15), then one report
mkdir -p results/params/dev_108_115
{ cat results/params_sac/dev_108_115/episodes.csv; for s in 0 1 2 3; do tail -n +2 runs/eval_params_goal_s$s/episodes.csv; done; } \
    > results/params/dev_108_115/episodes.csv
python -m training.cli report --episodes results/params/dev_108_115/episodes.csv --reference nmpc_offset_free_view \
    --pool params_goal=params_goal_s0,params_goal_s1,params_goal_s2,params_goal_s3 --out results/params/dev_108_115 \
    --title "NMPC parameters learned by SAC on the goal reward, FollowRandom-v0, development seeds 108-115"
# section 4: the per-solve profile (one world, one thread, not niced, beside two niced trainings) ...
(cd bench && python -c "import json, os, sys; sys.path.insert(0, '..'); from params_training_speed import PROFILED, \
profile_solves; print(json.dumps({'load_before': os.getloadavg(), 'profile': [profile_solves(*p) for p in PROFILED]}))") \
    > results/params/solve_profile.json
# ... and the levers against today's residual path, in one run (not niced)
(cd bench && python params_training_speed.py --steps 800 --residual-steps 200 --learning-starts 64 \
    --settings residual,params,params_2x512,params_1x1024,params_16_worlds --out ../results/params/training_speed.json)
# ... the same with the profile, re-run when the load had dropped (14:38 UTC, load average 2.9)
(cd bench && python params_training_speed.py --steps 1600 --residual-steps 300 --learning-starts 64 --profile \
    --settings residual,params,params_2x512,params_1x1024,params_16_worlds --out ../results/params/training_speed_quiet.json)
# the headroom's last three rules, flown after the trainings (the random rule into a copy, merged into headroom.json)
python bench/params_headroom.py --seeds 100:116 --rules random --out /tmp/headroom_random.json
python bench/params_headroom.py --seeds 100:116 --rules "distance gain |e|,offset +0.2" --out results/params/headroom.json
python bench/params_headroom.py --report --out results/params/headroom.json
# ---- Pure RL under mismatch: obstacles (issue 14, the rest; docs/training.md "Pure RL under mismatch: obstacles";
# helper purerl3, 2026-12-16 15:53- UTC, shared 2-core machine, load average 8-10 with other helpers' benchmarks):
# the two-phase recipe of "Pricing the bounds" as ONE run from scratch on FollowObstaclesRandom-v0: the default
# curriculum's four stages without a price, then the excess price c = 2 and the proximity price k = 1 from 8M env
# steps (training.curriculum.CurriculumConfig.proximity_prices, per stage), c = 4 from 12M; no --init-model, no
# actor delay. Four training seeds at once, one thread each, niced, 18M env steps each, capped at 4800 s.
CUR='{"stage_steps": [0, 1000000, 2000000, 3000000, 8000000, 12000000], "difficulties": [0.0, 0.4, 0.7, 1.0, 1.0, 1.0],
      "penalties": [0.1, 0.25, 0.5, 0.5, 0.5, 0.5], "excess_penalties": [0.0, 0.0, 0.0, 0.0, 2.0, 4.0],
      "proximity_prices": [0.0, 0.0, 0.0, 0.0, 1.0, 1.0]}'
for s in 1000 1001 1002 1003; do  # four at once
  OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 nice -n 10 python -m training.cli train --algo lean_ppo \
      --env UAVPerception/FollowObstaclesRandom-v0 --timesteps 18000000 --no-progress --eval-freq 1000000 \
      --eval-episodes 16 --set lean_ppo.num_minibatches=16 --seed $s --max-seconds 4800 \
      --out runs/fobr/single_s$s --curriculum "$CUR" &
done; wait
# development evaluation (seeds 100-199; appended to results/pure_rl/dev_eval.jsonl), the learning curves
python results/pure_rl/dev_eval.py --seeds 100:200 runs/fobr/single_s100{0,1,2,3}/final_model.zip \
    --pool single_obstacles_pooled --json results/pure_rl/dev_eval.jsonl
R=results/pure_rl/run_dirs  # copied small: config, curriculum, final model, eval
python results/pure_rl/plot_curves.py --episode-steps 800 --out results/pure_rl/learning_curves_obstacles.png \
    s1000=$R/single_obstacles_s1000 s1001=$R/single_obstacles_s1001 s1002=$R/single_obstacles_s1002 s1003=$R/single_obstacles_s1003
# the held-out seeds 200-249, once: the NMPC row (15:57-16:25 UTC, beside the trainings) and the four final models
# (17:09 UTC) in two invocations of the same code, their episodes.csv concatenated, then one report and the goals
python -m training.cli benchmark --policy nmpc --env UAVPerception/FollowObstaclesRandom-v0 --seeds 200:250 --worlds 8 \
    --threads 1 --out runs/heldout_obstacles/nmpc
python -m training.cli benchmark --policy ppo_single_s1000=$R/single_obstacles_s1000/final_model.zip \
    --policy ppo_single_s1001=$R/single_obstacles_s1001/final_model.zip \
    --policy ppo_single_s1002=$R/single_obstacles_s1002/final_model.zip \
    --policy ppo_single_s1003=$R/single_obstacles_s1003/final_model.zip \
    --env UAVPerception/FollowObstaclesRandom-v0 --seeds 200:250 --out runs/heldout_obstacles/ppo
heldout_report() {  # OUT RUNS PREFIX TITLE: RUNS/{nmpc,ppo}/episodes.csv concatenated into OUT, the report, the goals
  { cat $2/nmpc/episodes.csv; tail -n +2 $2/ppo/episodes.csv; } > $1/episodes.csv
  python -m training.cli report --episodes $1/episodes.csv --out $1 --title "$4" \
      --pool ${3}pooled=${3}s1000,${3}s1001,${3}s1002,${3}s1003
  python results/pure_rl/heldout_goals.py $1/episodes.csv --prefix ${3}s --obstacles --json $1/goals.json
}
heldout_report results/pure_rl/heldout_obstacles runs/heldout_obstacles ppo_single_ \
    "Pure RL (lean PPO, one run from scratch) vs the NMPC, FollowObstaclesRandom-v0, held-out seeds 200-249"
# ---- issue 13 section 3, third pass: smaller action and paired reward (helper params4, 2026-12-16 18:58-20:55 UTC,
# shared 2-core machine, load average 11-15 from the other helpers' jobs) ----
# the paired signal of the best constant change on development seeds 100-115 (each world with its shadow world
# flying action 0), and its tables (the repricing of the violation price included)
python bench/params_headroom.py --seeds 100:116 --reward paired --rules "schedule (action 0),offset -0.2" \
    --out results/params/paired/signal.json
python bench/params_headroom.py --report --out results/params/paired/signal.json
# the baselines on fresh development seeds 116-147 (not used by the search, the headroom or the earlier passes)
python -m training.cli benchmark --policy nmpc_offset_free_view --policy nmpc_schedule --env UAVPerception/FollowRandom-v0 \
    --seeds 116:148 --reference nmpc_offset_free_view --worlds 8 --threads 1 --out runs/eval_paired_base_116_147
mkdir -p results/params/paired/base_116_147
cp runs/eval_paired_base_116_147/{episodes.csv,summary.md,summary.json,summary.csv} results/params/paired/base_116_147/
# the constant offset -0.2 m on the same fresh seeds, against nmpc_schedule (action 0) and nmpc_offset_free_view
python bench/params_headroom.py --seeds 116:148 --threads 1 --rules "schedule (action 0),offset -0.2" \
    --out results/params/paired/fresh_116_147.json
python bench/params_headroom.py --report --out results/params/paired/fresh_116_147.json \
    --compare results/params/paired/base_116_147/episodes.csv:nmpc_offset_free_view
# the paired-reward SAC on the offset alone (started two at a time, niced, one NMPC thread each; see docs/training.md
# "NMPC parameters on a paired reward" for why these did not finish in the session)
for s in 0 1; do
  OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 nice -n 10 python -m training.cli train --algo sac --nmpc-params \
      --base nmpc_offset_free_view --env UAVPerception/FollowRandom-v0 --timesteps 8000 --seed $s \
      --set sac.learning_starts=100 --set params.actor_delay=200 --set params.threads=1 --set params.reward=paired \
      --set params.action=offset --set params.violation_price=5 --no-progress --out runs/paired_s$s &
done; wait
# ---- issue 14, the yaw spin-up (docs/training.md "The yaw spin-up"; 2026-12-16 19:00-20:50 UTC, load average 13-15:
# four trainings niced beside four helpers) ----
# the trace on development seeds 100-131, the four single-run models
R=results/pure_rl/run_dirs
for s in 1000 1001 1002 1003; do python results/pure_rl/yaw_trace.py rates $R/single_obstacles_s$s; done
for T in 300 450; do
  python results/pure_rl/yaw_trace.py handover $R/single_obstacles_s1002 $R/single_obstacles_s1001 $T
  python results/pure_rl/yaw_trace.py handover $R/single_obstacles_s1001 $R/single_obstacles_s1002 $T
done
for s in 1000 1001 1002 1003; do for f in 1.0 0.9 0.0; do
  python results/pure_rl/yaw_trace.py damper $R/single_obstacles_s$s $f
done; done
# two fine-tunes of the single-run models under the yaw-rate price, y = 0.5 then y = 2 (all four at once each)
yaw_finetune() {  # SEED INIT_ZIP OUT Y ACTOR_DELAY MAX_SECONDS
  OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 nice -n 10 python -m training.cli train --algo lean_ppo \
      --env UAVPerception/FollowObstaclesRandom-v0 --timesteps 3000000 --no-progress --eval-freq 1000000 \
      --eval-episodes 16 --set lean_ppo.num_minibatches=16 --seed $1 --max-seconds $6 --init-model $2 --out $3 \
      --curriculum "{\"stage_steps\": [0], \"difficulties\": [1.0], \"penalties\": [0.5], \"excess_penalties\": [4.0],
                     \"proximity_prices\": [1.0], \"yaw_rate_prices\": [$4], \"actor_delay\": $5}"
}
for s in 1000 1001 1002 1003; do yaw_finetune $s $R/single_obstacles_s$s/final_model.zip runs/fobr_yaw/yaw_s$s 0.5 500000 2700 & done; wait
for s in 1000 1001 1002 1003; do yaw_finetune $s runs/fobr_yaw/yaw_s$s/final_model.zip runs/fobr_yaw/yaw2_s$s 2.0 200000 2100 & done; wait
python results/pure_rl/dev_eval.py --seeds 100:200 runs/fobr_yaw/yaw_s100{0,1,2,3}/final_model.zip --pool yaw_pooled \
    --json results/pure_rl/dev_eval.jsonl
python results/pure_rl/dev_eval.py --seeds 100:200 runs/fobr_yaw/yaw2_s100{0,1,2,3}/final_model.zip --pool yaw2_pooled \
    --json results/pure_rl/dev_eval.jsonl
# the ablation at equal steps (training seed 1001 only): the same two fine-tunes with y = 0
for pair in "$R/single_obstacles_s1001/final_model.zip runs/fobr_yaw/noyaw_s1001 500000 2700" \
            "runs/fobr_yaw/noyaw_s1001/final_model.zip runs/fobr_yaw/noyaw2_s1001 200000 2100"; do
  set -- $pair; yaw_finetune 1001 $1 $2 0.0 $3 $4
done
python results/pure_rl/dev_eval.py --seeds 100:200 runs/fobr_yaw/noyaw2_s1001/final_model.zip --json results/pure_rl/dev_eval.jsonl
# (run directories copied small to results/pure_rl/run_dirs/fobr_{yaw,yaw2,noyaw,noyaw2}_s100*)
# the development seeds met three goals, so the held-out seeds 250-299 of this id (200-249 were seen), once (20:30-20:43 UTC)
python -m training.cli benchmark --policy ppo_yaw_s1000=$R/fobr_yaw2_s1000/final_model.zip \
    --policy ppo_yaw_s1001=$R/fobr_yaw2_s1001/final_model.zip --policy ppo_yaw_s1002=$R/fobr_yaw2_s1002/final_model.zip \
    --policy ppo_yaw_s1003=$R/fobr_yaw2_s1003/final_model.zip --env UAVPerception/FollowObstaclesRandom-v0 \
    --seeds 250:300 --out runs/heldout_obstacles_250/ppo
python -m training.cli benchmark --policy nmpc --env UAVPerception/FollowObstaclesRandom-v0 --seeds 250:300 --worlds 8 \
    --threads 1 --out runs/heldout_obstacles_250/nmpc
heldout_report results/pure_rl/heldout_obstacles_250 runs/heldout_obstacles_250 ppo_yaw_ \
    "Pure RL (lean PPO, single run + yaw-priced fine-tunes) vs the NMPC, FollowObstaclesRandom-v0, held-out seeds 250-299"
# ---- issue 14, the clearance priced from a margin (docs/training.md "Pure RL: the clearance priced from a margin";
# helper purerl5, 2026-12-16 22:00- UTC, shared 2-core machine beside the lead's NMPC trainings) ----
# where the yaw-priced models enter d_min (development seeds 100-131; one summary line per model)
R=results/pure_rl/run_dirs
(cd results/pure_rl && for s in 1000 1001 1002 1003; do
  python clearance_trace.py run_dirs/fobr_yaw2_s$s --json clearance_trace.jsonl; done)
# the NMPC row of the fresh held-out seeds 300-349 (run first: it does not depend on the fine-tunes), niced, one thread
OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 nice -n 5 python -m training.cli benchmark --policy nmpc \
    --env UAVPerception/FollowObstaclesRandom-v0 --seeds 300:350 --worlds 8 --threads 1 --out runs/heldout_obstacles_300/nmpc
# one fine-tune of each yaw-priced model with the clearance price q (clearance_prices) from the margin m d_min above
# d_min (clearance_margin) on top of the last recipe's prices (w 0.5, c 4, k 1, y 2); one at a time, one thread, niced
clearance_finetune() {  # SEED OUT Q
  OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 nice -n 5 python -m training.cli train --algo lean_ppo \
      --env UAVPerception/FollowObstaclesRandom-v0 --timesteps 3000000 --no-progress --eval-freq 1000000 \
      --eval-episodes 16 --set lean_ppo.num_minibatches=16 --seed $1 --max-seconds 1500 \
      --init-model $R/fobr_yaw2_s$1/final_model.zip --out $2 \
      --curriculum "{\"stage_steps\": [0], \"difficulties\": [1.0], \"penalties\": [0.5], \"excess_penalties\": [4.0],
                     \"proximity_prices\": [1.0], \"yaw_rate_prices\": [2.0], \"clearance_prices\": [$3],
                     \"clearance_margin\": 0.5, \"actor_delay\": 200000}"
}
clearance_finetune2() {  # SEED INIT_ZIP OUT Q: the second fine-tune, 2M env steps, actor delay 100k
  OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 nice -n 5 python -m training.cli train --algo lean_ppo \
      --env UAVPerception/FollowObstaclesRandom-v0 --timesteps 2000000 --no-progress --eval-freq 1000000 \
      --eval-episodes 16 --set lean_ppo.num_minibatches=16 --seed $1 --max-seconds 1500 --init-model $2 --out $3 \
      --curriculum "{\"stage_steps\": [0], \"difficulties\": [1.0], \"penalties\": [0.5], \"excess_penalties\": [4.0],
                     \"proximity_prices\": [1.0], \"yaw_rate_prices\": [2.0], \"clearance_prices\": [$4],
                     \"clearance_margin\": 0.5, \"actor_delay\": 100000}"
}
# q = 2 (3M steps), then q = 4 (2M steps); the ablation (training seed 1001): the same two fine-tunes with q = 0
for s in 1000 1001 1002 1003; do clearance_finetune $s runs/fobr_clear/clear_s$s 2.0; done
clearance_finetune 1001 runs/fobr_clear/noclear_s1001 0.0
for s in 1000 1001 1002 1003; do
  clearance_finetune2 $s runs/fobr_clear/clear_s$s/final_model.zip runs/fobr_clear/clear2_s$s 4.0; done
clearance_finetune2 1001 runs/fobr_clear/noclear_s1001/final_model.zip runs/fobr_clear/noclear2_s1001 0.0
# development seeds 100-199 (appended to results/pure_rl/dev_eval.jsonl) and the traces of the q = 2 models
python results/pure_rl/dev_eval.py --seeds 100:200 runs/fobr_clear/clear_s100{0,1,2,3}/final_model.zip --pool clear_pooled \
    --json results/pure_rl/dev_eval.jsonl
python results/pure_rl/dev_eval.py --seeds 100:200 runs/fobr_clear/noclear_s1001/final_model.zip --json results/pure_rl/dev_eval.jsonl
python results/pure_rl/dev_eval.py --seeds 100:200 runs/fobr_clear/clear2_s100{0,1,2,3}/final_model.zip --pool clear2_pooled \
    --json results/pure_rl/dev_eval.jsonl
python results/pure_rl/dev_eval.py --seeds 100:200 runs/fobr_clear/noclear2_s1001/final_model.zip --json results/pure_rl/dev_eval.jsonl
(cd results/pure_rl && for r in clear clear2; do for s in 1000 1001 1002 1003; do
  python clearance_trace.py run_dirs/fobr_${r}_s$s --json clearance_trace.jsonl; done; done)
# (run directories copied small to results/pure_rl/run_dirs/fobr_{clear,clear2,noclear,noclear2}_s100*)
python results/pure_rl/plot_curves.py --episode-steps 800 --out results/pure_rl/learning_curves_clearance.png \
    q2_s1000=$R/fobr_clear_s1000 q2_s1001=$R/fobr_clear_s1001 q2_s1002=$R/fobr_clear_s1002 q2_s1003=$R/fobr_clear_s1003 \
    q0_s1001=$R/fobr_noclear_s1001 q4_s1000=$R/fobr_clear2_s1000 q4_s1001=$R/fobr_clear2_s1001 \
    q4_s1002=$R/fobr_clear2_s1002 q4_s1003=$R/fobr_clear2_s1003 q0b_s1001=$R/fobr_noclear2_s1001
# the fresh held-out seeds 300-349 (200-299 of this id were seen by the earlier recipes), once, 23:11-23:18 UTC: the
# final models (q = 4, ppo_clear2_*; the report row) and the q = 2 ones (ppo_clear_*) in one benchmark, the NMPC row
# above (21:59-22:17 UTC), the same code; their episodes.csv concatenated, one report, the goals of each recipe
heldout_rounds() {  # FIRST:END NAME "TITLE" A B B_GOALS: the rounds A (the report row) and B of four training seeds
  # each (ppo_A_s*, ppo_B_s* from $R/fobr_A_s*/final_model.zip) in one benchmark, joined to the NMPC row already in
  # runs/NAME/nmpc; one report pooling each round, the goals of A (goals.json) and of B (B_GOALS) under results/pure_rl/NAME
  local seeds=$1 name=$2 title=$3 a=$4 b=$5 goals_b=$6 P="" r s
  for r in $a $b; do for s in 1000 1001 1002 1003; do P="$P --policy ppo_${r}_s$s=$R/fobr_${r}_s$s/final_model.zip"; done; done
  OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 nice -n 5 python -m training.cli benchmark $P \
      --env UAVPerception/FollowObstaclesRandom-v0 --seeds $seeds --out runs/$name/ppo
  local O=results/pure_rl/$name
  { cat runs/$name/nmpc/episodes.csv; tail -n +2 runs/$name/ppo/episodes.csv; } > $O/episodes.csv
  python -m training.cli report --episodes $O/episodes.csv --out $O --title "$title" \
      --pool ppo_${a}_pooled=ppo_${a}_s1000,ppo_${a}_s1001,ppo_${a}_s1002,ppo_${a}_s1003 \
      --pool ppo_${b}_pooled=ppo_${b}_s1000,ppo_${b}_s1001,ppo_${b}_s1002,ppo_${b}_s1003
  python results/pure_rl/heldout_goals.py $O/episodes.csv --prefix ppo_${a}_s --obstacles --json $O/goals.json
  python results/pure_rl/heldout_goals.py $O/episodes.csv --prefix ppo_${b}_s --obstacles --json $O/$goals_b
}
heldout_rounds 300:350 heldout_obstacles_300 \
    "Pure RL (lean PPO, yaw- and clearance-priced fine-tunes) vs the NMPC, FollowObstaclesRandom-v0, fresh held-out seeds 300-349" \
    clear2 clear goals_q2.json
# ---- issue 13 section 3, fourth pass: the paired-reward runs trained and the final table (lead, 2026-12-16
# 21:58-00:00 UTC, shared 2-core machine, load average 4-8 from three helpers' jobs) ----
# (the six benchmarks below were run once more after distance_error_late was added; the rows of the first run equal
# them on every column both have)
# four training seeds of the offset alone on the paired reward, violation price 10 (between 5 and J's 50: see
# docs/training.md "Fourth pass"), 24k env steps each (2,400 agent decisions over 8 worlds), two at a time;
# the runs are kept as results/params/paired_s0 ... paired_s3
# the offsets one run chooses over a development episode: python results/params/action_trace.py results/params/paired_s0 150
paired_run() {  # SEED [ENV] [OUT] [ENV_KWARGS_JSON]: FollowRandom-v0 into runs/fr_s$SEED unless given
  OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 python -m training.cli train --algo sac --nmpc-params \
      --base nmpc_offset_free_view --env ${2:-UAVPerception/FollowRandom-v0} ${4:+--env-kwargs "$4"} --timesteps 24000 --seed $1 \
      --set sac.learning_starts=100 --set params.actor_delay=300 --set params.threads=1 --set params.reward=paired \
      --set params.action=offset --set params.violation_price=10 --set checkpoint_freq=0 --no-progress \
      --out ${3:-runs/fr_s$1}
}
paired_run 0 & paired_run 1 & wait
paired_run 2 & paired_run 3 & wait
# the final table on the held-out seeds 200-299 (untouched by issue 13 until this run): the base and the searched
# schedule, the four runs two per process, then one report per reference pooling the four training seeds per scenario
final_eval() {  # OUT POLICY... (the env, seeds and env kwargs: $EVAL_ENV, $EVAL_SEEDS, $EVAL_KWARGS; FollowRandom-v0
                # 200:300 and none unless set)
  local out=$1; shift
  OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 python -m training.cli benchmark $(printf -- "--policy %s " "$@") \
      --env ${EVAL_ENV:-UAVPerception/FollowRandom-v0} ${EVAL_KWARGS:+--env-kwargs "$EVAL_KWARGS"} \
      --seeds ${EVAL_SEEDS:-200:300} --worlds 8 --threads 1 \
      --out runs/$out
}
final_eval final_fr_ofv nmpc_offset_free_view & final_eval final_fr_sched nmpc_schedule &
for s in 0 1 2 3; do final_eval final_fr_s$s params_paired_s$s=runs/fr_s$s & done; wait
final_tables() {  # O POOL "TITLE" FIRST_RUN RUN...: the runs' episodes.csv joined (the first with its header) into
  # $O/episodes.csv, then one report per reference (the base, the schedule) pooling POOL's training seeds 0-3
  local O=$1 P=$2 title=$3 first=$4 r; shift 4
  mkdir -p $O
  { cat runs/$first/episodes.csv; for r in "$@"; do tail -n +2 runs/$r/episodes.csv; done; } > $O/episodes.csv
  for ref in nmpc_offset_free_view nmpc_schedule; do
    python -m training.cli report --episodes $O/episodes.csv --reference $ref \
        --pool $P=${P}_s0,${P}_s1,${P}_s2,${P}_s3 --out $O/vs_$ref --title "$title"
  done
}
final_rows() {  # OUT LABEL RUNS: final_eval of the base (runs/OUT_ofv), the schedule (OUT_sched) and the four runs
                # RUNS0 ... RUNS3 (labels LABEL_s0 ... LABEL_s3, into OUT_s0 ... OUT_s3), two at a time
  final_eval $1_ofv nmpc_offset_free_view & final_eval $1_sched nmpc_schedule; wait
  final_eval $1_s0 $2_s0=${3}0 & final_eval $1_s1 $2_s1=${3}1; wait
  final_eval $1_s2 $2_s2=${3}2 & final_eval $1_s3 $2_s3=${3}3; wait
}
final_tables results/params/final_200_299 params_paired \
    "NMPC parameters learned by SAC (paired reward, offset alone), FollowRandom-v0, held-out seeds 200-299" \
    final_fr_ofv final_fr_sched final_fr_s{0,1,2,3}
# ---- issue 14, the field of view priced from a margin (docs/training.md "Pure RL: the field of view priced from a
# margin"; helper purerl6, 2026-12-17 01:12- UTC, shared 2-core machine beside the lead's NMPC-in-the-loop SAC runs,
# load average 4-9; every job niced, one thread, one heavy job at a time) ----
R=results/pure_rl/run_dirs
# the NMPC row of the fresh held-out seeds 350-399 (run first: it does not depend on the fine-tunes; not looked at
# before the recipe was chosen)
OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 nice -n 5 python -m training.cli benchmark --policy nmpc \
    --env UAVPerception/FollowObstaclesRandom-v0 --seeds 350:400 --worlds 8 --threads 1 --out runs/heldout_obstacles_350/nmpc
# where the clearance-priced models lose the target (development seeds 100-131; one summary line per model)
(cd results/pure_rl && for r in yaw2_s1000 yaw2_s1001 clear2_s1000 clear2_s1001 clear2_s1002 clear2_s1003; do
  python view_trace.py run_dirs/fobr_$r --json view_trace.jsonl; done)
# one more fine-tune of each clearance-priced model (q = 4 -> 6) with the FoV price u (fov_prices) from the margin mu
# (fov_margin) inside the FoV's edges, on top of the last recipe's prices (w 0.5, c 4, k 1, y 2, m 0.5); 2M env steps
fov_finetune() {  # SEED INIT_ZIP OUT Q U
  OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 nice -n 5 python -m training.cli train --algo lean_ppo \
      --env UAVPerception/FollowObstaclesRandom-v0 --timesteps 2000000 --no-progress --eval-freq 1000000 \
      --eval-episodes 16 --set lean_ppo.num_minibatches=16 --seed $1 --max-seconds 1500 --init-model $2 --out $3 \
      --curriculum "{\"stage_steps\": [0], \"difficulties\": [1.0], \"penalties\": [0.5], \"excess_penalties\": [4.0],
                     \"proximity_prices\": [1.0], \"yaw_rate_prices\": [2.0], \"clearance_prices\": [$4],
                     \"clearance_margin\": 0.5, \"fov_prices\": [$5], \"fov_margin\": 0.5, \"actor_delay\": 100000}"
}
# a first probe (at commit b862735, where the price was the binary out-of-view step, CurriculumConfig.view_prices,
# since replaced by fov_prices): q = 6 and u = 1 per out-of-view step, seeds 1001 and 1003 (run_dirs/fobr_view_s100*)
# round 1: q = 6, u = 1 from the q = 4 models; the ablation (training seed 1001): the same with u = 0
for s in 1000 1001 1002 1003; do fov_finetune $s $R/fobr_clear2_s$s/final_model.zip runs/fobr_fov/fov_s$s 6.0 1.0; done
fov_finetune 1001 $R/fobr_clear2_s1001/final_model.zip runs/fobr_fov/nofov_s1001 6.0 0.0
# round 2: q = 6, u = 2 from round 1 (its final models, copied unchanged to $R/fobr_fov_s*)
for s in 1000 1001 1002 1003; do fov_finetune $s runs/fobr_fov/fov_s$s/final_model.zip runs/fobr_fov/fov2_s$s 6.0 2.0; done
# (run directories copied small to results/pure_rl/run_dirs/fobr_{view,fov,fov2,nofov}_s100*)
# development seeds 100-199 (appended to results/pure_rl/dev_eval.jsonl) and the view traces (view_trace.jsonl)
python results/pure_rl/dev_eval.py --seeds 100:200 runs/fobr_view/view_s100{1,3}/final_model.zip --json results/pure_rl/dev_eval.jsonl
python results/pure_rl/dev_eval.py --seeds 100:200 runs/fobr_fov/fov_s100{0,1,2,3}/final_model.zip --pool fov_pooled \
    --json results/pure_rl/dev_eval.jsonl
python results/pure_rl/dev_eval.py --seeds 100:200 runs/fobr_fov/nofov_s1001/final_model.zip --json results/pure_rl/dev_eval.jsonl
python results/pure_rl/dev_eval.py --seeds 100:200 runs/fobr_fov/fov2_s100{0,1,2,3}/final_model.zip --pool fov2_pooled \
    --json results/pure_rl/dev_eval.jsonl
(cd results/pure_rl && for r in fov_s1000 fov_s1001 nofov_s1001 fov2_s1000 fov2_s1001 fov2_s1002 fov2_s1003 nofov2_s1001; do
  python view_trace.py run_dirs/fobr_$r --json view_trace.jsonl; done)
python results/pure_rl/plot_curves.py --episode-steps 800 --out results/pure_rl/learning_curves_fov.png \
    r1_s1000=$R/fobr_fov_s1000 r1_s1001=$R/fobr_fov_s1001 r1_s1002=$R/fobr_fov_s1002 r1_s1003=$R/fobr_fov_s1003 \
    u0_s1001=$R/fobr_nofov_s1001 u0b_s1001=$R/fobr_nofov2_s1001 r2_s1000=$R/fobr_fov2_s1000 r2_s1001=$R/fobr_fov2_s1001 \
    r2_s1002=$R/fobr_fov2_s1002 r2_s1003=$R/fobr_fov2_s1003
# the ablation's second round (training seed 1001, q = 6, u = 0 from the first; run after the held-out benchmark)
fov_finetune 1001 runs/fobr_fov/nofov_s1001/final_model.zip runs/fobr_fov/nofov2_s1001 6.0 0.0
python results/pure_rl/dev_eval.py --seeds 100:200 runs/fobr_fov/nofov2_s1001/final_model.zip --json results/pure_rl/dev_eval.jsonl
# the report row fixed on the development seeds (round 2, ppo_fov2_*; docs/training.md says the rule), then the fresh
# held-out seeds 350-399 once, 02:20-02:28 UTC: round 2 and round 1 (ppo_fov_*, a second row fixed before the run) in
# one benchmark, the NMPC row above, the same code; their episodes.csv concatenated, one report, the goals of each round
heldout_rounds 350:400 heldout_obstacles_350 \
    "Pure RL (lean PPO, yaw-, clearance- and FoV-priced fine-tunes) vs the NMPC, FollowObstaclesRandom-v0, fresh held-out seeds 350-399" \
    fov2 fov goals_round1.json


# ---- issue 13 section 3, fifth pass: FollowObstaclesRandom-v0 with the fourth pass's recipe unchanged (lead,
# 2026-12-17 01:12-02:30 UTC, shared 2-core machine, load average 4-10 beside two helpers' jobs) ----
# four training seeds, paired_run above on the other env, all four at once; kept as
# results/params/fobr_paired_s0 ... fobr_paired_s3
for s in 0 1 2 3; do paired_run $s UAVPerception/FollowObstaclesRandom-v0 runs/fobr_s$s & done; wait
# the final table on held-out seeds 200-249 (untouched by issue 13 until this run; 200-299 was planned, the second
# half was dropped for the session's CPU before any episode of it was flown): base, schedule, the four runs
export EVAL_ENV=UAVPerception/FollowObstaclesRandom-v0 EVAL_SEEDS=200:250
final_eval final_fobr_ofv_a nmpc_offset_free_view & final_eval final_fobr_sched_a nmpc_schedule &
for s in 0 1 2 3; do final_eval final_fobr_s${s}_a fobr_params_paired_s$s=runs/fobr_s$s & done; wait
unset EVAL_ENV EVAL_SEEDS
final_tables results/params/final_fobr_200_249 fobr_params_paired \
    "NMPC parameters learned by SAC (paired reward, offset alone), FollowObstaclesRandom-v0, held-out seeds 200-249" \
    final_fobr_ofv_a final_fobr_sched_a final_fobr_s{0,1,2,3}_a

# ---- issue 14, round 3 of the FoV-priced fine-tunes (lead, 2026-12-17 02:39-03:00 UTC; docs/training.md "Round 3";
# the report rule was fixed before any round-3 run) ----
# q = 10 (from 6), u = 2, 2M env steps from each round-2 model, two at a time, niced beside CI (fov_finetune above)
R=results/pure_rl/run_dirs
for s in 1000 1001 1002 1003; do fov_finetune $s $R/fobr_fov2_s$s/final_model.zip runs/fobr_fov3/fov3_s$s 10.0 2.0; done
# (run directories copied small to $R/fobr_fov3_s100*)
python results/pure_rl/dev_eval.py --seeds 100:200 runs/fobr_fov3/fov3_s100{0,1,2,3}/final_model.zip --pool fov3_pooled \
    --json results/pure_rl/dev_eval.jsonl
python results/pure_rl/plot_curves.py --episode-steps 800 --out results/pure_rl/learning_curves_fov3.png \
    r3_s1000=$R/fobr_fov3_s1000 r3_s1001=$R/fobr_fov3_s1001 r3_s1002=$R/fobr_fov3_s1002 r3_s1003=$R/fobr_fov3_s1003
# the fresh held-out seeds 400-449 (flown by no policy before), once: the NMPC row (started before the dev eval, not
# looked at before it), then round 3 (the report row by the rule) and round 2 (a second row fixed before the run)
OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 nice -n 10 python -m training.cli benchmark --policy nmpc \
    --env UAVPerception/FollowObstaclesRandom-v0 --seeds 400:450 --worlds 8 --threads 1 --out runs/heldout_obstacles_400/nmpc
heldout_rounds 400:450 heldout_obstacles_400 \
    "Pure RL (lean PPO, yaw-, clearance- and FoV-priced fine-tunes, round 3) vs the NMPC, FollowObstaclesRandom-v0, fresh held-out seeds 400-449" \
    fov3 fov2 goals_round2.json

# ---- issue 14, round 4: obstacle contacts as constraint terminations (CaT), from the round-3 models (lead,
# 2026-12-17 04:10-04:57 UTC, a fresh quiet 2-core machine; docs/training.md "Round 4"; the report rule was fixed
# before any round-4 model was evaluated; it failed, so no held-out run was made) ----
cat_finetune() {  # SEED INIT_ZIP OUT P DEPTH STEPS Q: round 3's prices with the clearance price Q and a termination of
                  # probability P inside d_min (full from DEPTH d_min deep on), STEPS env steps
  OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 nice -n 5 python -m training.cli train --algo lean_ppo \
      --env UAVPerception/FollowObstaclesRandom-v0 --timesteps $6 --no-progress --eval-freq 1000000 \
      --eval-episodes 16 --set lean_ppo.num_minibatches=16 --seed $1 --max-seconds 1500 --init-model $2 --out $3 \
      --curriculum "{\"stage_steps\": [0], \"difficulties\": [1.0], \"penalties\": [0.5], \"excess_penalties\": [4.0],
                     \"proximity_prices\": [1.0], \"yaw_rate_prices\": [2.0], \"clearance_prices\": [$7],
                     \"clearance_margin\": 0.5, \"fov_prices\": [2.0], \"fov_margin\": 0.5,
                     \"termination_probabilities\": [$4], \"termination_depth\": $5, \"actor_delay\": 100000}"
}
bound_finetune() {  # SEED INIT_ZIP OUT STEPS C W: round 3's prices with the excess price C and the violation weight W
  OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 nice -n 5 python -m training.cli train --algo lean_ppo \
      --env UAVPerception/FollowObstaclesRandom-v0 --timesteps $4 --no-progress --eval-freq 1000000 \
      --eval-episodes 16 --set lean_ppo.num_minibatches=16 --seed $1 --max-seconds 1500 --init-model $2 --out $3 \
      --curriculum "{\"stage_steps\": [0], \"difficulties\": [1.0], \"penalties\": [$6], \"excess_penalties\": [$5],
                     \"proximity_prices\": [1.0], \"yaw_rate_prices\": [2.0], \"clearance_prices\": [10.0],
                     \"clearance_margin\": 0.5, \"fov_prices\": [2.0], \"fov_margin\": 0.5, \"actor_delay\": 100000}"
}
R=results/pure_rl/run_dirs
# the fresh held-out seeds 450-499: the NMPC row first (04:10-04:16), kept unread in runs/ since the rule failed
OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 nice -n 10 python -m training.cli benchmark --policy nmpc \
    --env UAVPerception/FollowObstaclesRandom-v0 --seeds 450:500 --worlds 8 --threads 1 --out runs/heldout_obstacles_450/nmpc
# round 4: p = 0.5, depth 0.1, q = 10, 2M env steps from each round-3 model; the ablation at equal steps on training
# seed 1002 (the largest development obstacle mean of round 3) with p = 0. (The first s1000 run stopped with NaN
# actions: its 1024 worlds truncated together, and the reward statistics' update got an empty batch; fixed in
# RunningNorm.update, then rerun.) Run directories copied small to $R/fobr_cat_s100* and $R/fobr_nocat_s1002.
for s in 1000 1001 1002 1003; do cat_finetune $s $R/fobr_fov3_s$s/final_model.zip runs/fobr_cat/cat_s$s 0.5 0.1 2000000 10.0; done
cat_finetune 1002 $R/fobr_fov3_s1002/final_model.zip runs/fobr_cat/nocat_s1002 0.0 0.1 2000000 10.0
python results/pure_rl/dev_eval.py --seeds 100:200 runs/fobr_cat/cat_s100{0,1,2,3}/final_model.zip --pool cat_pooled \
    --json results/pure_rl/dev_eval.jsonl
python results/pure_rl/dev_eval.py --seeds 100:200 runs/fobr_cat/nocat_s1002/final_model.zip --json results/pure_rl/dev_eval.jsonl
python results/pure_rl/dev_eval.py --seeds 100:200 $R/fobr_fov3_s100{0,1,2,3}/final_model.zip --pool fov3_here  # printed only
# the development sweep after the rule failed (training seeds 1002 and 1003, 8M env steps unless said; runs/fobr_sweep):
# D p = 0; E p = 0.5 depth 0.1 with q = 0; F p = 0.5 depth 0.1 with q = 10; G c = 1; H c = 1, w = 0.2. (A, B, C and the
# first round-4 runs used a first version of the termination that left the reward unchanged, not kept: their commands
# were cat_finetune with p = 0.5 / depth 0.1 (A, 8M), p = 1 / depth 0.02 (B 2M, C 8M), q = 10.)
S=runs/fobr_sweep
for s in 1002 1003; do
  cat_finetune $s $R/fobr_fov3_s$s/final_model.zip $S/D_s$s 0.0 0.1 8000000 10.0
  bound_finetune $s $R/fobr_fov3_s$s/final_model.zip $S/G_s$s 8000000 1.0 0.5
  bound_finetune $s $R/fobr_fov3_s$s/final_model.zip $S/H_s$s 8000000 1.0 0.2
done
cat_finetune 1002 $R/fobr_fov3_s1002/final_model.zip $S/E_s1002 0.5 0.1 8000000 0.0
cat_finetune 1002 $R/fobr_fov3_s1002/final_model.zip $S/F_s1002 0.5 0.1 8000000 10.0
python results/pure_rl/dev_eval.py --seeds 100:200 $S/{D,G,H}_s100{2,3}/final_model.zip $S/{E,F}_s1002/final_model.zip \
    --json results/pure_rl/dev_sweep_cat.jsonl

# ---- issue 13 section 5, the sensing="camera" table: the fourth pass's recipe unchanged on FollowRandom-v0 with the
# camera sensor (lead, 2026-12-17 05:34 UTC-, the fresh quiet 2-core machine; docs/training.md "Sixth pass") ----
# the recipe and the report set (seeds 200-249 with the camera, flown before only by the NMPC variants of issue 11's
# sensing benchmark) fixed before any run; no development evaluation, no selection; kept as results/params/cam_paired_s*
# paired_run and final_eval above, with the camera's env kwargs
CAM='{"sensing": "camera"}'
paired_run 0 UAVPerception/FollowRandom-v0 runs/fr_cam_s0 "$CAM" & paired_run 1 UAVPerception/FollowRandom-v0 runs/fr_cam_s1 "$CAM"; wait
paired_run 2 UAVPerception/FollowRandom-v0 runs/fr_cam_s2 "$CAM" & paired_run 3 UAVPerception/FollowRandom-v0 runs/fr_cam_s3 "$CAM"; wait
export EVAL_SEEDS=200:250 EVAL_KWARGS="$CAM"
final_rows final_cam params_paired_cam runs/fr_cam_s
unset EVAL_SEEDS EVAL_KWARGS
final_tables results/params/final_cam_200_249 params_paired_cam \
    "NMPC parameters learned by SAC (paired reward, offset alone), FollowRandom-v0 with sensing=camera, held-out seeds 200-249" \
    final_cam_ofv final_cam_sched final_cam_s{0,1,2,3}
# the same on FollowObstaclesRandom-v0 with the camera (05:53-06:2x UTC; the first pair niced beside the CI run), kept
# as results/params/fobr_cam_paired_s*; the table on seeds 200-249 with the camera
E=UAVPerception/FollowObstaclesRandom-v0
paired_run 0 $E runs/fobr_cam_s0 "$CAM" & paired_run 1 $E runs/fobr_cam_s1 "$CAM"; wait
paired_run 2 $E runs/fobr_cam_s2 "$CAM" & paired_run 3 $E runs/fobr_cam_s3 "$CAM"; wait
export EVAL_ENV=$E EVAL_SEEDS=200:250 EVAL_KWARGS="$CAM"
final_rows final_fobr_cam fobr_params_paired_cam runs/fobr_cam_s
unset EVAL_ENV EVAL_SEEDS EVAL_KWARGS
final_tables results/params/final_fobr_cam_200_249 fobr_params_paired_cam \
    "NMPC parameters learned by SAC (paired reward, offset alone), FollowObstaclesRandom-v0 with sensing=camera, held-out seeds 200-249" \
    final_fobr_cam_ofv final_fobr_cam_sched final_fobr_cam_s{0,1,2,3}

# ---- issue 14, round 5: the crowded training layout (lead, 2026-12-17 06:48 UTC-, the fast quiet 2-core machine) ----
# Report rule fixed at 06:48 UTC before any round-5 run: round 5 (every training episode with four obstacles,
# CurriculumConfig.obstacle_counts = [[4, 4]], round 3's prices, 4M env steps from each round-3 model) becomes the
# report row if on the development seeds 100-199, four training seeds pooled, its obstacle-violation mean is below
# both round 3's re-evaluated here and the equal-steps ablation's (the same fine-tune on the id's layout, 1-4
# obstacles), its in-view IQM is at least 0.92 and its early-end fraction at most 0.03; then the fresh seeds 450-499
# once (the NMPC row flown at 04:10, not read), round 3 and the ablation as rows fixed in advance; otherwise none.
crowd_finetune() {  # SEED INIT_ZIP OUT STEPS COUNTS: round 3's prices, the training layouts' obstacle count COUNTS
                    # ('[4, 4]') or the id's ('' : no override), STEPS env steps
  local counts=""
  [ -n "$5" ] && counts="\"obstacle_counts\": [$5],"
  OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 nice -n 5 python -m training.cli train --algo lean_ppo \
      --env UAVPerception/FollowObstaclesRandom-v0 --timesteps $4 --no-progress --eval-freq 1000000 \
      --eval-episodes 16 --set lean_ppo.num_minibatches=16 --seed $1 --max-seconds 1500 --init-model $2 --out $3 \
      --curriculum "{\"stage_steps\": [0], \"difficulties\": [1.0], \"penalties\": [0.5], \"excess_penalties\": [4.0],
                     \"proximity_prices\": [1.0], \"yaw_rate_prices\": [2.0], \"clearance_prices\": [10.0], $counts
                     \"clearance_margin\": 0.5, \"fov_prices\": [2.0], \"fov_margin\": 0.5, \"actor_delay\": 100000}"
}
C=runs/fobr_crowd
for s in 1000 1001 1002 1003; do
  crowd_finetune $s $R/fobr_fov3_s$s/final_model.zip $C/crowd_s$s 4000000 '[4, 4]' &
  crowd_finetune $s $R/fobr_fov3_s$s/final_model.zip $C/same_s$s 4000000 ''; wait
done

# ---- issue 13 section 3, "minus its base" everywhere (lead, 2026-12-17 06:56 UTC): the committed residual benchmarks
# re-reported with each residual agent (and pool) against its base NMPC (uavpe report --base); the numbers of the
# existing tables are unchanged (summary.json compared entry by entry), the summaries gain the base table
title() { head -1 $1/summary.md | sed 's/^# //'; }
D=results/offset_free/follow_random
POOLS=(--pool residual_of_final_seeds0-3=residual_of_final,residual_of_s1_final,residual_of_s2_final,residual_of_s3_final
       --pool residual_of_best_seeds0-3=residual_of_best,residual_of_s1_best,residual_of_s2_best,residual_of_s3_best)
B=(); for l in residual_of_final residual_of_best residual_of_s{1,2,3}_{final,best} residual_of_{final,best}_seeds0-3; do B+=(--base $l=nmpc_offset_free); done
uavpe report --episodes $D/episodes.csv --out $D --title "$(title $D)" "${POOLS[@]}" "${B[@]}" > /dev/null
D=results/offset_free/track_trajectory_random
B=(); for l in residual_of_{best,final} residual_of_cp_{best,final}; do B+=(--base $l=nmpc_offset_free); done
uavpe report --episodes $D/episodes.csv --out $D --title "$(title $D)" "${B[@]}" > /dev/null
D=results/view_weights/follow_random
POOLS_50=(--pool residual_of_final_seeds0-3=residual_of_final,residual_of_s1_final,residual_of_s2_final,residual_of_s3_final
          --pool residual_of_best_seeds0-3=residual_of_best,residual_of_s1_best,residual_of_s2_best,residual_of_s3_best
          --pool residual_ofv_final_seeds0-3=residual_ofv_s0_final,residual_ofv_s1_final,residual_ofv_s2_final,residual_ofv_s3_final
          --pool residual_ofv_best_seeds0-3=residual_ofv_s0_best,residual_ofv_s1_best,residual_ofv_s2_best,residual_ofv_s3_best)
B=(); for l in residual_of_final residual_of_best residual_of_s{1,2,3}_{final,best} residual_of_{final,best}_seeds0-3; do B+=(--base $l=nmpc_offset_free); done
for l in residual_ofv_s{0,1,2,3}_{final,best} residual_ofv_{final,best}_seeds0-3; do B+=(--base $l=nmpc_offset_free_view); done
uavpe report --episodes $D/episodes.csv --out $D --title "$(title $D)" "${POOLS_50[@]}" "${B[@]}" > /dev/null
D=results/heldout/follow_random
POOL_HELDOUT=(--pool residual_ofv_best_seeds0-3=residual_ofv_s0_best,residual_ofv_s1_best,residual_ofv_s2_best,residual_ofv_s3_best)
B=(); for l in residual_ofv_s{0,1,2,3}_best residual_ofv_best_seeds0-3; do B+=(--base $l=nmpc_offset_free_view); done
uavpe report --episodes $D/episodes.csv --out $D --title "$(title $D)" "${POOL_HELDOUT[@]}" "${B[@]}" > /dev/null

# issue 14 round 5 (continued): development seeds 100-199 (06:58 UTC): round 5 pooled 0.0061 < the ablation's 0.0087
# and round 3's 0.0113 here, in view 1.0, early ends 0.015: the rule passed. Run directories copied small to
# $R/fobr_crowd_s100* and $R/fobr_same_s100*. Then the fresh held-out seeds 450-499 once: round 5 (the report row),
# round 3 and the ablation (rows fixed by the rule), joined to the NMPC row flown at 04:10
python results/pure_rl/dev_eval.py --seeds 100:200 runs/fobr_crowd/crowd_s100{0,1,2,3}/final_model.zip --pool crowd_pooled \
    --json results/pure_rl/dev_eval.jsonl
python results/pure_rl/dev_eval.py --seeds 100:200 runs/fobr_crowd/same_s100{0,1,2,3}/final_model.zip --pool same_pooled \
    --json results/pure_rl/dev_eval.jsonl
P=""; for r in crowd fov3 same; do for s in 1000 1001 1002 1003; do P="$P --policy ppo_${r}_s$s=$R/fobr_${r}_s$s/final_model.zip"; done; done
OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 nice -n 5 python -m training.cli benchmark $P \
    --env UAVPerception/FollowObstaclesRandom-v0 --seeds 450:500 --out runs/heldout_obstacles_450/ppo
O=results/pure_rl/heldout_obstacles_450; mkdir -p $O
{ cat runs/heldout_obstacles_450/nmpc/episodes.csv; tail -n +2 runs/heldout_obstacles_450/ppo/episodes.csv; } > $O/episodes.csv
python -m training.cli report --episodes $O/episodes.csv --out $O \
    --title "Pure RL (lean PPO, round 5: the crowded training layout) vs the NMPC, FollowObstaclesRandom-v0, fresh held-out seeds 450-499" \
    --pool ppo_crowd_pooled=ppo_crowd_s1000,ppo_crowd_s1001,ppo_crowd_s1002,ppo_crowd_s1003 \
    --pool ppo_fov3_pooled=ppo_fov3_s1000,ppo_fov3_s1001,ppo_fov3_s1002,ppo_fov3_s1003 \
    --pool ppo_same_pooled=ppo_same_s1000,ppo_same_s1001,ppo_same_s1002,ppo_same_s1003
python results/pure_rl/heldout_goals.py $O/episodes.csv --prefix ppo_crowd_s --obstacles --json $O/goals.json
python results/pure_rl/heldout_goals.py $O/episodes.csv --prefix ppo_fov3_s --obstacles --json $O/goals_round3.json
python results/pure_rl/heldout_goals.py $O/episodes.csv --prefix ppo_same_s --obstacles --json $O/goals_ablation.json
# a secondary check, not the report (07:02 UTC, after the held-out run): round 5 on the earlier held-out sets 300-449,
# which earlier rounds' reports had flown (never used to develop or select round 5), against the NMPC rows committed
# with those reports (results/pure_rl/heldout_obstacles_{300,350,400}/episodes.csv)
P=""; for s in 1000 1001 1002 1003; do P="$P --policy ppo_crowd_s$s=$R/fobr_crowd_s$s/final_model.zip"; done
OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 nice -n 5 python -m training.cli benchmark $P \
    --env UAVPerception/FollowObstaclesRandom-v0 --seeds 300:450 --out runs/crowd_300_449
python results/pure_rl/seed_sets.py

# ---- issue 13 section 5, seventh pass: the fourth pass's recipe with the two changes its note named, a smaller
# offset bound and more decisions (lead, 2026-12-17 07:10 UTC-, the fast quiet 2-core machine) ----
# The rule, fixed at 07:10 UTC before any run: params SAC with the offset alone bounded at +-0.15 m (from 0.5),
# the paired reward, violation price 10, 72,000 env steps (7,200 decisions over 8 worlds, 3x the fourth pass), the
# critic alone for the first 300 decisions, training seeds 0-3; no development evaluation and no selection; judged
# once on FollowRandom-v0 seeds 300-399 (never flown by an issue-13 policy) by section 5's goal against
# nmpc_offset_free_view and nmpc_schedule, pooled over the four seeds; runs kept as results/params/small_s*
small_run() {  # SEED [ENV] [OUT] [ENV_KWARGS_JSON]: the seventh pass's run, FollowRandom-v0 into runs/fr_small_s$SEED
                # unless given
  OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 python -m training.cli train --algo sac --nmpc-params \
      --base nmpc_offset_free_view --env ${2:-UAVPerception/FollowRandom-v0} ${4:+--env-kwargs "$4"} --timesteps 72000 --seed $1 \
      --set sac.learning_starts=100 --set params.actor_delay=300 --set params.threads=1 --set params.reward=paired \
      --set params.action=offset --set params.offset_bound=0.15 --set params.violation_price=10 \
      --set checkpoint_freq=0 --no-progress --out ${3:-runs/fr_small_s$1}
}
small_run 0 & small_run 1; wait
small_run 2 & small_run 3; wait
export EVAL_SEEDS=300:400
final_rows final_small params_small runs/fr_small_s
unset EVAL_SEEDS
final_tables results/params/final_small_300_399 params_small \
    "NMPC parameters learned by SAC (paired reward, offset alone within 0.15 m, 72k env steps), FollowRandom-v0, held-out seeds 300-399" \
    final_small_ofv final_small_sched final_small_s{0,1,2,3}
# the same recipe on FollowObstaclesRandom-v0 (rule fixed at 07:49 UTC, after the FollowRandom-v0 table and before
# any run on this id: the seventh pass's recipe unchanged, no development evaluation, judged once on seeds 300-349,
# never flown by an issue-13 policy); runs kept as results/params/fobr_small_s*
E=UAVPerception/FollowObstaclesRandom-v0
# (run as fobr_small_run, this command with the id and the directory written in)
small_run 0 $E runs/fobr_small_s0 & small_run 1 $E runs/fobr_small_s1; wait
small_run 2 $E runs/fobr_small_s2 & small_run 3 $E runs/fobr_small_s3; wait
export EVAL_ENV=$E EVAL_SEEDS=300:350
final_rows final_fobr_small fobr_params_small runs/fobr_small_s
unset EVAL_ENV EVAL_SEEDS
final_tables results/params/final_fobr_small_300_349 fobr_params_small \
    "NMPC parameters learned by SAC (paired reward, offset alone within 0.15 m, 72k env steps), FollowObstaclesRandom-v0, held-out seeds 300-349" \
    final_fobr_small_ofv final_fobr_small_sched final_fobr_small_s{0,1,2,3}
# the violations' paired mean beside the tables' IQM (08:45 UTC, after both tables)
python results/params/paired_means.py results/params/final_small_300_399/episodes.csv params_small_s
python results/params/paired_means.py results/params/final_fobr_small_300_349/episodes.csv fobr_params_small_s
# the same recipe on FollowRandom-v0 with sensing="camera" (rule fixed at 07:50 UTC, after the FollowRandom-v0 ideal
# table and before any camera run: the seventh pass's recipe unchanged with the camera's env kwargs, no development
# evaluation, judged once on seeds 400-499 with the camera, never flown by an issue-13 policy); runs kept as
# results/params/cam_small_s*. Its first two runs were started at 07:50 beside the FollowObstaclesRandom-v0 runs and
# stopped at 08:03 (about a quarter done, nothing read from them) so that those could finish inside that session; the
# block was run unchanged the next day (training 09:17-09:46 UTC, evaluation 10:16-10:36 UTC, quiet 2-core machine)
CAM='{"sensing": "camera"}'
small_run 0 UAVPerception/FollowRandom-v0 runs/fr_cam_small_s0 "$CAM" & small_run 1 UAVPerception/FollowRandom-v0 runs/fr_cam_small_s1 "$CAM"; wait
small_run 2 UAVPerception/FollowRandom-v0 runs/fr_cam_small_s2 "$CAM" & small_run 3 UAVPerception/FollowRandom-v0 runs/fr_cam_small_s3 "$CAM"; wait
export EVAL_SEEDS=400:500 EVAL_KWARGS="$CAM"
final_rows final_cam_small params_small_cam runs/fr_cam_small_s
unset EVAL_SEEDS EVAL_KWARGS
final_tables results/params/final_cam_small_400_499 params_small_cam \
    "NMPC parameters learned by SAC (seventh pass), FollowRandom-v0 with sensing=camera, held-out seeds 400-499" \
    final_cam_small_ofv final_cam_small_sched final_cam_small_s{0,1,2,3}
# the same recipe on FollowObstaclesRandom-v0 with sensing="camera" (rule fixed at 09:17 UTC 2026-12-17, before any
# run of this block: the seventh pass's recipe unchanged with the camera's env kwargs, no development evaluation,
# judged once on seeds 350-399 with the camera, flown by no issue-13 policy and by no policy with the camera on this id;
# the goal read as for the ideal tables: against both references the paired IQM's interval excludes 0 on distance
# error or in view, violations' upper bound <= +0.001, no more early ends; the violations' paired mean reported
# beside them); runs kept as results/params/fobr_cam_small_s* (training 09:46-10:16 UTC, evaluation 10:36-10:48 UTC,
# queued with everything else at 09:17; the FollowRandom-v0 camera table was read at 10:37 while it ran, and nothing
# in this block changed)
small_run 0 $E runs/fobr_cam_small_s0 "$CAM" & small_run 1 $E runs/fobr_cam_small_s1 "$CAM"; wait
small_run 2 $E runs/fobr_cam_small_s2 "$CAM" & small_run 3 $E runs/fobr_cam_small_s3 "$CAM"; wait
export EVAL_ENV=$E EVAL_SEEDS=350:400 EVAL_KWARGS="$CAM"
final_rows final_fobr_cam_small fobr_params_small_cam runs/fobr_cam_small_s
unset EVAL_ENV EVAL_SEEDS EVAL_KWARGS
final_tables results/params/final_fobr_cam_small_350_399 fobr_params_small_cam \
    "NMPC parameters learned by SAC (seventh pass), FollowObstaclesRandom-v0 with sensing=camera, held-out seeds 350-399" \
    final_fobr_cam_small_ofv final_fobr_cam_small_sched final_fobr_cam_small_s{0,1,2,3}
python results/params/paired_means.py results/params/final_cam_small_400_499/episodes.csv params_small_cam_s
python results/params/paired_means.py results/params/final_fobr_cam_small_350_399/episodes.csv fobr_params_small_cam_s
# the offsets the FollowRandom-v0 runs choose, with and without the camera (11:19 UTC, after both camera tables; a
# diagnostic on development seeds 100-115, nothing selected on it)
for s in 0 1 2 3; do python results/params/offset_stats.py results/params/cam_small_s$s --sensing camera; done > cam.jsonl &
for s in 0 1 2 3; do python results/params/offset_stats.py results/params/small_s$s; done > ideal.jsonl; wait
cat cam.jsonl ideal.jsonl > results/params/offset_stats.jsonl
