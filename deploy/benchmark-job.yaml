# The 3DMatch / 3DLoMatch benchmark split across the cluster's GPU nodes: an Indexed Job whose pod K
# registers shard K+1 of N through the cofinet-service of its node (the DaemonSet, reached over the host's
# /dev/shm and /tmp/iceoryx2, as any producer does), then a second Job joins the shards into one table.
#
#   kubectl apply -f deploy/benchmark-job.yaml          # the N shards
#   kubectl wait --for=condition=complete job/cofinet-benchmark --timeout=24h
#   kubectl create job cofinet-benchmark-merge --from=cronjob/cofinet-benchmark-merge
#   kubectl logs job/cofinet-benchmark-merge            # the table (also /results/all/benchmark.md)
#
# The benchmark folder (fragments/, 3DMatch/, 3DLoMatch/) sits on the claim cofinet-benchmark-data; the
# results go to cofinet-benchmark-results, one folder a shard: a pod that restarts resumes its shard.
# Keep `completions`, `parallelism` and the N of --shard equal.
apiVersion: batch/v1
kind: Job
metadata:
  name: cofinet-benchmark
spec:
  completionMode: Indexed
  completions: 4
  parallelism: 4
  backoffLimitPerIndex: 3
  template:
    metadata:
      labels: {app: cofinet-benchmark}
    spec:
      restartPolicy: Never
      hostIPC: true
      nodeSelector:
        nvidia.com/gpu.present: "true"
      # One shard a node: each uses its own node's service.
      topologySpreadConstraints:
        - maxSkew: 1
          topologyKey: kubernetes.io/hostname
          whenUnsatisfiable: DoNotSchedule
          labelSelector:
            matchLabels: {app: cofinet-benchmark}
      securityContext:
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
      containers:
        - name: shard
          image: cofinet:latest
          command: ["/bin/sh", "-c"]
          args:
            - >-
              exec /usr/local/bin/cofinet-bench benchmark /data --service cofinet
              --shard $((JOB_COMPLETION_INDEX + 1))/4
              --out /results/shard-$JOB_COMPLETION_INDEX --no-progress
          env:
            - {name: COFINET_BENCH_RESULTS, value: /results/tables}
          resources:
            requests: {cpu: "1", memory: 1Gi}
          volumeMounts:
            - {name: data, mountPath: /data, readOnly: true}
            - {name: results, mountPath: /results}
            - {name: iceoryx2, mountPath: /tmp/iceoryx2}
            - {name: shm, mountPath: /dev/shm}
      volumes:
        - name: data
          persistentVolumeClaim: {claimName: cofinet-benchmark-data, readOnly: true}
        - name: results
          persistentVolumeClaim: {claimName: cofinet-benchmark-results}
        - name: iceoryx2
          hostPath: {path: /tmp/iceoryx2, type: Directory}
        - name: shm
          hostPath: {path: /dev/shm, type: Directory}
---
# The join: registers nothing (no service, no GPU), reads every shard's results and scores them as one run
# beside the authors' est.log. A suspended CronJob, so that it runs only when created from it (above).
apiVersion: batch/v1
kind: CronJob
metadata:
  name: cofinet-benchmark-merge
spec:
  schedule: "0 0 1 1 *"
  suspend: true
  jobTemplate:
    spec:
      backoffLimit: 1
      template:
        spec:
          restartPolicy: Never
          securityContext:
            runAsUser: 10001
            runAsGroup: 10001
            fsGroup: 10001
          containers:
            - name: merge
              image: cofinet:latest
              command: ["/bin/sh", "-c"]
              args:
                - >-
                  exec /usr/local/bin/cofinet-bench benchmark /data --merge /results/shard-*
                  --out /results/all --compare authors=cofinet_official_est.log --no-progress
              env:
                - {name: COFINET_BENCH_RESULTS, value: /results/all}
              volumeMounts:
                - {name: data, mountPath: /data, readOnly: true}
                - {name: results, mountPath: /results}
          volumes:
            - name: data
              persistentVolumeClaim: {claimName: cofinet-benchmark-data, readOnly: true}
            - name: results
              persistentVolumeClaim: {claimName: cofinet-benchmark-results}
